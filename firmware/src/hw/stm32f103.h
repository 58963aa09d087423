/* The STM32F103 registers this firmware uses, written from RM0008 (reference manual, rev. 21) and
 * PM0056 (Cortex-M3 programming manual). Only what is needed; no vendor headers. */
#ifndef STM32F103_H
#define STM32F103_H

#include <stdint.h>

#define REG32(addr) (*(volatile uint32_t *)(addr))

/* RCC (RM0008 7.3) */
#define RCC_BASE 0x40021000u
#define RCC_CR REG32(RCC_BASE + 0x00)
#define RCC_CFGR REG32(RCC_BASE + 0x04)
#define RCC_AHBENR REG32(RCC_BASE + 0x14)
#define RCC_APB2ENR REG32(RCC_BASE + 0x18)
#define RCC_APB1ENR REG32(RCC_BASE + 0x1C)
#define RCC_CSR REG32(RCC_BASE + 0x24)
#define RCC_CR_HSEON (1u << 16)
#define RCC_CR_HSERDY (1u << 17)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)
#define RCC_CFGR_SW_PLL (2u << 0)
#define RCC_CFGR_SWS_MASK (3u << 2)
#define RCC_CFGR_SWS_PLL (2u << 2)
#define RCC_CFGR_PPRE1_DIV2 (4u << 8)
#define RCC_CFGR_PLLSRC_HSE (1u << 16)
#define RCC_CFGR_PLLMUL9 (7u << 18)
#define RCC_AHBENR_DMA1EN (1u << 0)
#define RCC_APB2ENR_AFIOEN (1u << 0)
#define RCC_APB2ENR_IOPAEN (1u << 2)
#define RCC_APB2ENR_IOPBEN (1u << 3)
#define RCC_APB2ENR_IOPCEN (1u << 4)
#define RCC_APB2ENR_TIM1EN (1u << 11)
#define RCC_APB2ENR_USART1EN (1u << 14)
#define RCC_APB1ENR_TIM2EN (1u << 0)
#define RCC_APB1ENR_TIM3EN (1u << 1)
#define RCC_APB1ENR_TIM4EN (1u << 2)
#define RCC_APB1ENR_I2C2EN (1u << 22)
#define RCC_CSR_RMVF (1u << 24)
#define RCC_CSR_IWDGRSTF (1u << 29)

/* Flash interface (RM0008 3.3.3) */
#define FLASH_ACR REG32(0x40022000u)
#define FLASH_ACR_LATENCY2 (2u << 0)
#define FLASH_ACR_PRFTBE (1u << 4)

/* GPIO (RM0008 9.2): 4 configuration bits per pin, CRL pins 0-7, CRH pins 8-15 */
#define GPIOA_BASE 0x40010800u
#define GPIOB_BASE 0x40010C00u
#define GPIOC_BASE 0x40011000u
#define GPIO_CRL(b) REG32((b) + 0x00)
#define GPIO_CRH(b) REG32((b) + 0x04)
#define GPIO_IDR(b) REG32((b) + 0x08)
#define GPIO_ODR(b) REG32((b) + 0x0C)
#define GPIO_BSRR(b) REG32((b) + 0x10)
#define GPIO_BRR(b) REG32((b) + 0x14)
#define GPIO_MODE_OUT_PP_2MHZ 0x2u
#define GPIO_MODE_AF_PP_50MHZ 0xBu
#define GPIO_MODE_AF_OD_50MHZ 0xFu
#define GPIO_MODE_OUT_OD_50MHZ 0x7u
#define GPIO_MODE_IN_FLOATING 0x4u
#define GPIO_MODE_IN_PULL 0x8u   /* pull-up if the ODR bit is 1, pull-down if 0 */

/* AFIO (RM0008 9.4) */
#define AFIO_MAPR REG32(0x40010004u)
#define AFIO_MAPR_SWJ_MASK (7u << 24)
#define AFIO_MAPR_SWJ_NOJTAG (2u << 24)   /* JTAG off, SWD on: frees PA15, PB3, PB4 */

/* Timers (RM0008 14.4 advanced TIM1, 15.4 general TIM2-4) */
#define TIM1_BASE 0x40012C00u
#define TIM2_BASE 0x40000000u
#define TIM3_BASE 0x40000400u
#define TIM4_BASE 0x40000800u
#define TIM_CR1(b) REG32((b) + 0x00)
#define TIM_SMCR(b) REG32((b) + 0x08)
#define TIM_DIER(b) REG32((b) + 0x0C)
#define TIM_SR(b) REG32((b) + 0x10)
#define TIM_EGR(b) REG32((b) + 0x14)
#define TIM_CCMR1(b) REG32((b) + 0x18)
#define TIM_CCMR2(b) REG32((b) + 0x1C)
#define TIM_CCER(b) REG32((b) + 0x20)
#define TIM_CNT(b) REG32((b) + 0x24)
#define TIM_PSC(b) REG32((b) + 0x28)
#define TIM_ARR(b) REG32((b) + 0x2C)
#define TIM_CCR1(b) REG32((b) + 0x34)
#define TIM_CCR2(b) REG32((b) + 0x38)
#define TIM_CCR3(b) REG32((b) + 0x3C)
#define TIM_BDTR(b) REG32((b) + 0x44)
#define TIM_CR1_CEN (1u << 0)
#define TIM_CR1_ARPE (1u << 7)
#define TIM_EGR_UG (1u << 0)
#define TIM_SMCR_SMS_ENCODER3 (3u << 0)     /* count on both edges of TI1 and TI2: x4 */
#define TIM_CCMR1_CC1S_TI1 (1u << 0)
#define TIM_CCMR1_IC1F(n) ((uint32_t)(n) << 4)
#define TIM_CCMR1_CC2S_TI2 (1u << 8)
#define TIM_CCMR1_IC2F(n) ((uint32_t)(n) << 12)
#define TIM_CCMR_OC1M_PWM1 (6u << 4)       /* also OC3M in CCMR2 */
#define TIM_CCMR_OC1PE (1u << 3)
#define TIM_CCMR_OC2M_PWM1 (6u << 12)
#define TIM_CCMR_OC2PE (1u << 11)
#define TIM_CCER_CC1NE (1u << 2)
#define TIM_CCER_CC2NE (1u << 6)
#define TIM_CCER_CC3NE (1u << 10)
#define TIM_BDTR_MOE (1u << 15)

/* USART (RM0008 27.6) */
#define USART1_BASE 0x40013800u
#define USART_SR(b) REG32((b) + 0x00)
#define USART_DR(b) REG32((b) + 0x04)
#define USART_BRR(b) REG32((b) + 0x08)
#define USART_CR1(b) REG32((b) + 0x0C)
#define USART_CR3(b) REG32((b) + 0x14)
#define USART_SR_TXE (1u << 7)
#define USART_CR1_UE (1u << 13)
#define USART_CR1_TXEIE (1u << 7)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RE (1u << 2)
#define USART_CR3_DMAR (1u << 6)

/* DMA1 (RM0008 13.4); channel n = 1..7. USART1_RX is channel 5. */
#define DMA1_BASE 0x40020000u
#define DMA_CCR(n) REG32(DMA1_BASE + 0x08 + 20u * ((n) - 1u))
#define DMA_CNDTR(n) REG32(DMA1_BASE + 0x0C + 20u * ((n) - 1u))
#define DMA_CPAR(n) REG32(DMA1_BASE + 0x10 + 20u * ((n) - 1u))
#define DMA_CMAR(n) REG32(DMA1_BASE + 0x14 + 20u * ((n) - 1u))
#define DMA_CCR_EN (1u << 0)
#define DMA_CCR_CIRC (1u << 5)
#define DMA_CCR_MINC (1u << 7)
#define DMA_CCR_PL_HIGH (2u << 12)

/* I2C (RM0008 26.6) */
#define I2C2_BASE 0x40005800u
#define I2C_CR1(b) REG32((b) + 0x00)
#define I2C_CR2(b) REG32((b) + 0x04)
#define I2C_DR(b) REG32((b) + 0x10)
#define I2C_SR1(b) REG32((b) + 0x14)
#define I2C_SR2(b) REG32((b) + 0x18)
#define I2C_CCR(b) REG32((b) + 0x1C)
#define I2C_TRISE(b) REG32((b) + 0x20)
#define I2C_CR1_PE (1u << 0)
#define I2C_CR1_START (1u << 8)
#define I2C_CR1_STOP (1u << 9)
#define I2C_CR1_ACK (1u << 10)
#define I2C_CR1_POS (1u << 11)
#define I2C_CR1_SWRST (1u << 15)
#define I2C_SR1_SB (1u << 0)
#define I2C_SR1_ADDR (1u << 1)
#define I2C_SR1_BTF (1u << 2)
#define I2C_SR1_RXNE (1u << 6)
#define I2C_SR1_TXE (1u << 7)
#define I2C_SR1_AF (1u << 10)
#define I2C_CCR_FS (1u << 15)

/* Independent watchdog (RM0008 19.4) */
#define IWDG_KR REG32(0x40003000u)
#define IWDG_PR REG32(0x40003004u)
#define IWDG_RLR REG32(0x40003008u)
#define IWDG_SR REG32(0x4000300Cu)

/* Device electronic signature (RM0008 30.2): 96-bit unique ID */
#define UID_BASE 0x1FFFF7E8u

/* Cortex-M3 core (PM0056 4.4, 4.2) */
#define SYST_CSR REG32(0xE000E010u)
#define SYST_RVR REG32(0xE000E014u)
#define SYST_CVR REG32(0xE000E018u)
#define NVIC_ISER(n) REG32(0xE000E100u + 4u * (n))
#define IRQ_USART1 37u

#endif

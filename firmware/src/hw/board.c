/* Board support for the blue pill motor controller (register level). Pin map: firmware/README.md. */
#include "board.h"

#include "stm32f103.h"

#define PWM_PERIOD 3600u            /* 72 MHz / 3600 = 20 kHz, above hearing */
#define RX_SIZE 256u
#define TX_SIZE 256u
#define I2C_TIMEOUT_US 2000u
#define MPU_ADDR 0x68u

static volatile uint32_t g_ms;
static uint8_t rx_buf[RX_SIZE];
static uint32_t rx_tail;
static uint8_t tx_buf[TX_SIZE];
static volatile uint32_t tx_head, tx_tail;

void SysTick_Handler(void)
{
    g_ms++;
}

void board_peripheral_clocks(void)
{
    RCC_AHBENR |= RCC_AHBENR_DMA1EN;
    RCC_APB2ENR |= RCC_APB2ENR_AFIOEN | RCC_APB2ENR_IOPAEN | RCC_APB2ENR_IOPBEN | RCC_APB2ENR_IOPCEN
                   | RCC_APB2ENR_TIM1EN | RCC_APB2ENR_USART1EN;
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN | RCC_APB1ENR_TIM3EN | RCC_APB1ENR_TIM4EN | RCC_APB1ENR_I2C2EN;
}

bool board_clock_init(void)
{
    RCC_CR |= RCC_CR_HSEON;
    uint32_t spins = 0;
    while (!(RCC_CR & RCC_CR_HSERDY)) {
        if (++spins > 500000u) {        /* tens of ms on the 8 MHz HSI: the crystal does not start */
            return false;
        }
    }
    FLASH_ACR = FLASH_ACR_PRFTBE | FLASH_ACR_LATENCY2;   /* 2 wait states above 48 MHz */
    RCC_CFGR = RCC_CFGR_PLLSRC_HSE | RCC_CFGR_PLLMUL9 | RCC_CFGR_PPRE1_DIV2;
    RCC_CR |= RCC_CR_PLLON;
    while (!(RCC_CR & RCC_CR_PLLRDY)) {
    }
    RCC_CFGR |= RCC_CFGR_SW_PLL;
    while ((RCC_CFGR & RCC_CFGR_SWS_MASK) != RCC_CFGR_SWS_PLL) {
    }
    return true;
}

void board_systick_init(void)
{
    SYST_RVR = 72000u - 1u;
    SYST_CVR = 0u;
    SYST_CSR = 7u;      /* core clock, interrupt, enable */
}

uint32_t board_time_ms(void)
{
    return g_ms;
}

uint32_t board_time_us(void)
{
    uint32_t ms, val;
    do {
        ms = g_ms;
        val = SYST_CVR;
    } while (ms != g_ms);
    return ms * 1000u + (72000u - 1u - val) / 72u;
}

static void gpio_mode(uint32_t base, unsigned pin, uint32_t mode)
{
    volatile uint32_t *reg = pin < 8u ? &GPIO_CRL(base) : &GPIO_CRH(base);
    unsigned shift = (pin & 7u) * 4u;
    *reg = (*reg & ~(0xFu << shift)) | (mode << shift);
}

static void gpio_set(uint32_t base, unsigned pin, bool high)
{
    GPIO_BSRR(base) = high ? (1u << pin) : (1u << (pin + 16u));
}

typedef struct {
    uint32_t base;
    unsigned pin;
} pin_t;

/* L298N direction inputs: IN_A high and IN_B low turns a wheel forward (positive counts). */
static const pin_t IN_A[3] = {{GPIOA_BASE, 4}, {GPIOB_BASE, 0}, {GPIOB_BASE, 5}};
static const pin_t IN_B[3] = {{GPIOA_BASE, 5}, {GPIOB_BASE, 1}, {GPIOB_BASE, 12}};
static const pin_t ENCODER_PINS[6] = {{GPIOA_BASE, 0}, {GPIOA_BASE, 1}, {GPIOA_BASE, 6},
                                      {GPIOA_BASE, 7}, {GPIOB_BASE, 6}, {GPIOB_BASE, 7}};
static const uint32_t ENCODER_TIMERS[3] = {TIM2_BASE, TIM3_BASE, TIM4_BASE};
#define LATCH_OUT_PIN 3u    /* PB3 */
#define LATCH_IN_PIN 4u     /* PB4, switch to ground when engaged */
#define LED_PIN 13u         /* PC13, active low */

void board_gpio_init(void)
{
    AFIO_MAPR = (AFIO_MAPR & ~AFIO_MAPR_SWJ_MASK) | AFIO_MAPR_SWJ_NOJTAG;
    for (int i = 0; i < 3; i++) {
        gpio_set(IN_A[i].base, IN_A[i].pin, false);
        gpio_set(IN_B[i].base, IN_B[i].pin, false);
        gpio_mode(IN_A[i].base, IN_A[i].pin, GPIO_MODE_OUT_PP_2MHZ);
        gpio_mode(IN_B[i].base, IN_B[i].pin, GPIO_MODE_OUT_PP_2MHZ);
    }
    for (int i = 0; i < 6; i++) {
        gpio_set(ENCODER_PINS[i].base, ENCODER_PINS[i].pin, true);      /* pull-up */
        gpio_mode(ENCODER_PINS[i].base, ENCODER_PINS[i].pin, GPIO_MODE_IN_PULL);
    }
    for (unsigned pin = 13; pin <= 15; pin++) {
        gpio_set(GPIOB_BASE, pin, false);                               /* PWM pins low until */
        gpio_mode(GPIOB_BASE, pin, GPIO_MODE_OUT_PP_2MHZ);              /* TIM1 runs */
    }
    gpio_mode(GPIOA_BASE, 9, GPIO_MODE_AF_PP_50MHZ);                    /* USART1_TX */
    gpio_set(GPIOA_BASE, 10, true);
    gpio_mode(GPIOA_BASE, 10, GPIO_MODE_IN_PULL);                       /* USART1_RX */
    gpio_mode(GPIOB_BASE, 10, GPIO_MODE_AF_OD_50MHZ);                   /* I2C2_SCL */
    gpio_mode(GPIOB_BASE, 11, GPIO_MODE_AF_OD_50MHZ);                   /* I2C2_SDA */
    gpio_set(GPIOB_BASE, LATCH_OUT_PIN, false);
    gpio_mode(GPIOB_BASE, LATCH_OUT_PIN, GPIO_MODE_OUT_PP_2MHZ);
    gpio_set(GPIOB_BASE, LATCH_IN_PIN, true);
    gpio_mode(GPIOB_BASE, LATCH_IN_PIN, GPIO_MODE_IN_PULL);
    gpio_set(GPIOC_BASE, LED_PIN, true);
    gpio_mode(GPIOC_BASE, LED_PIN, GPIO_MODE_OUT_PP_2MHZ);
}

void board_encoders_init(void)
{
    for (int i = 0; i < 3; i++) {
        uint32_t t = ENCODER_TIMERS[i];
        TIM_CR1(t) = 0;
        TIM_SMCR(t) = TIM_SMCR_SMS_ENCODER3;
        /* TI1 and TI2 as inputs, filter fDTS/4 N=6 against motor noise. */
        TIM_CCMR1(t) = TIM_CCMR1_CC1S_TI1 | TIM_CCMR1_CC2S_TI2 | TIM_CCMR1_IC1F(6) | TIM_CCMR1_IC2F(6);
        TIM_CCER(t) = 0;
        TIM_ARR(t) = 0xFFFFu;
        TIM_CNT(t) = 0;
        TIM_CR1(t) = TIM_CR1_CEN;
    }
}

void board_encoders_read(uint16_t raw[3])
{
    for (int i = 0; i < 3; i++) {
        raw[i] = (uint16_t)TIM_CNT(ENCODER_TIMERS[i]);
    }
}

void board_pwm_init(void)
{
    uint32_t t = TIM1_BASE;
    TIM_PSC(t) = 0;
    TIM_ARR(t) = PWM_PERIOD - 1u;
    TIM_CCMR1(t) = TIM_CCMR_OC1M_PWM1 | TIM_CCMR_OC1PE | TIM_CCMR_OC2M_PWM1 | TIM_CCMR_OC2PE;
    TIM_CCMR2(t) = TIM_CCMR_OC1M_PWM1 | TIM_CCMR_OC1PE;                 /* channel 3 */
    /* Only the complementary outputs: with CCxE = 0 and CCxNE = 1, OCxN = OCxREF (RM0008 table 83). */
    TIM_CCER(t) = TIM_CCER_CC1NE | TIM_CCER_CC2NE | TIM_CCER_CC3NE;
    TIM_CCR1(t) = 0;
    TIM_CCR2(t) = 0;
    TIM_CCR3(t) = 0;
    TIM_BDTR(t) = TIM_BDTR_MOE;
    TIM_CR1(t) = TIM_CR1_ARPE;
    TIM_EGR(t) = TIM_EGR_UG;
    TIM_CR1(t) |= TIM_CR1_CEN;
    for (unsigned pin = 13; pin <= 15; pin++) {
        gpio_mode(GPIOB_BASE, pin, GPIO_MODE_AF_PP_50MHZ);              /* TIM1_CH1N..CH3N */
    }
}

static void set_compare(int wheel, uint32_t value)
{
    switch (wheel) {
    case 0: TIM_CCR1(TIM1_BASE) = value; break;
    case 1: TIM_CCR2(TIM1_BASE) = value; break;
    default: TIM_CCR3(TIM1_BASE) = value; break;
    }
}

void board_apply_outputs(const of_outputs_t *out)
{
    for (int i = 0; i < 3; i++) {
        switch (out->mode) {
        case OF_DRIVE_RUN: {
            float d = out->duty[i];
            bool forward = d >= 0.0f;
            float mag = forward ? d : -d;
            if (mag > 1.0f) {
                mag = 1.0f;
            }
            gpio_set(IN_A[i].base, IN_A[i].pin, forward);
            gpio_set(IN_B[i].base, IN_B[i].pin, !forward);
            set_compare(i, (uint32_t)(mag * (float)PWM_PERIOD + 0.5f));
            break;
        }
        case OF_DRIVE_BRAKE:
            gpio_set(IN_A[i].base, IN_A[i].pin, true);
            gpio_set(IN_B[i].base, IN_B[i].pin, true);
            set_compare(i, PWM_PERIOD);     /* enable fully on: the bridge shorts the motor */
            break;
        default:
            set_compare(i, 0);
            gpio_set(IN_A[i].base, IN_A[i].pin, false);
            gpio_set(IN_B[i].base, IN_B[i].pin, false);
            break;
        }
    }
    gpio_set(GPIOB_BASE, LATCH_OUT_PIN, out->latch_actuator_on);
}

void board_uart_init(void)
{
    uint32_t u = USART1_BASE;
    USART_BRR(u) = 625u;    /* 72 MHz / 115200 = 625.0 */
    USART_CR3(u) = USART_CR3_DMAR;
    DMA_CCR(5) = 0;
    DMA_CPAR(5) = (uint32_t)&USART_DR(u);
    DMA_CMAR(5) = (uint32_t)(uintptr_t)rx_buf;
    DMA_CNDTR(5) = RX_SIZE;
    DMA_CCR(5) = DMA_CCR_MINC | DMA_CCR_CIRC | DMA_CCR_PL_HIGH | DMA_CCR_EN;
    USART_CR1(u) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE;
    NVIC_ISER(IRQ_USART1 / 32u) = 1u << (IRQ_USART1 % 32u);
}

size_t board_uart_read(uint8_t *buf, size_t cap)
{
    uint32_t remaining = DMA_CNDTR(5);
    uint32_t head = (RX_SIZE - remaining) % RX_SIZE;
    size_t n = 0;
    while (rx_tail != head && n < cap) {
        buf[n++] = rx_buf[rx_tail];
        rx_tail = (rx_tail + 1u) % RX_SIZE;
    }
    return n;
}

bool board_uart_write(const uint8_t *data, size_t n)
{
    uint32_t head = tx_head, tail = tx_tail;
    uint32_t used = (head - tail) % TX_SIZE;
    if (n > TX_SIZE - 1u - used) {
        return false;
    }
    for (size_t i = 0; i < n; i++) {
        tx_buf[head] = data[i];
        head = (head + 1u) % TX_SIZE;
    }
    tx_head = head;
    USART_CR1(USART1_BASE) |= USART_CR1_TXEIE;
    return true;
}

void USART1_IRQHandler(void)
{
    uint32_t u = USART1_BASE;
    if ((USART_SR(u) & USART_SR_TXE) && (USART_CR1(u) & USART_CR1_TXEIE)) {
        if (tx_tail != tx_head) {
            USART_DR(u) = tx_buf[tx_tail];
            tx_tail = (tx_tail + 1u) % TX_SIZE;
        } else {
            USART_CR1(u) &= ~USART_CR1_TXEIE;
        }
    }
}

/* I2C2 master, polled with timeouts so a stuck bus never stalls the control loop for long. */
static bool i2c_wait_sr1(uint32_t flag)
{
    uint32_t start = board_time_us();
    while (!(I2C_SR1(I2C2_BASE) & flag)) {
        if ((I2C_SR1(I2C2_BASE) & I2C_SR1_AF) || (uint32_t)(board_time_us() - start) > I2C_TIMEOUT_US) {
            return false;
        }
    }
    return true;
}

static void delay_us(uint32_t us)
{
    uint32_t start = board_time_us();
    while ((uint32_t)(board_time_us() - start) < us) {
    }
}

/* A gyro reset mid-transfer can hold SDA low forever: clock SCL by hand (up to 9 pulses) until the
 * slave lets go, then make a STOP condition (UM10204 3.1.16, "bus clear"). */
static void i2c_bus_clear(void)
{
    const unsigned scl = 10, sda = 11;     /* PB10, PB11 */
    gpio_set(GPIOB_BASE, scl, true);
    gpio_set(GPIOB_BASE, sda, true);
    gpio_mode(GPIOB_BASE, scl, GPIO_MODE_OUT_OD_50MHZ);
    gpio_mode(GPIOB_BASE, sda, GPIO_MODE_OUT_OD_50MHZ);
    delay_us(5);
    for (int i = 0; i < 9 && !(GPIO_IDR(GPIOB_BASE) & (1u << sda)); i++) {
        gpio_set(GPIOB_BASE, scl, false);
        delay_us(5);
        gpio_set(GPIOB_BASE, scl, true);
        delay_us(5);
    }
    gpio_set(GPIOB_BASE, sda, false);      /* STOP: SDA rises while SCL is high */
    delay_us(5);
    gpio_set(GPIOB_BASE, sda, true);
    delay_us(5);
    gpio_mode(GPIOB_BASE, scl, GPIO_MODE_AF_OD_50MHZ);
    gpio_mode(GPIOB_BASE, sda, GPIO_MODE_AF_OD_50MHZ);
}

static void i2c_init(void)
{
    uint32_t b = I2C2_BASE;
    I2C_CR1(b) = 0;
    i2c_bus_clear();
    I2C_CR1(b) = I2C_CR1_SWRST;
    I2C_CR1(b) = 0;
    I2C_CR2(b) = 36u;                   /* APB1 at 36 MHz */
    I2C_CCR(b) = I2C_CCR_FS | 30u;      /* 400 kHz: 36 MHz / (3 x 30) */
    I2C_TRISE(b) = 11u;                 /* 300 ns x 36 MHz + 1 */
    I2C_CR1(b) = I2C_CR1_PE | I2C_CR1_ACK;
}

static bool i2c_fail(void)
{
    I2C_CR1(I2C2_BASE) |= I2C_CR1_STOP;
    I2C_SR1(I2C2_BASE) = 0;             /* clear AF */
    return false;
}

static bool i2c_start_addr(uint8_t addr_rw)
{
    uint32_t b = I2C2_BASE;
    I2C_CR1(b) |= I2C_CR1_START;
    if (!i2c_wait_sr1(I2C_SR1_SB)) {
        return false;
    }
    I2C_DR(b) = addr_rw;
    return i2c_wait_sr1(I2C_SR1_ADDR);
}

static bool i2c_write_reg(uint8_t reg, uint8_t value)
{
    uint32_t b = I2C2_BASE;
    if (!i2c_start_addr((uint8_t)(MPU_ADDR << 1))) {
        return i2c_fail();
    }
    (void)I2C_SR1(b);
    (void)I2C_SR2(b);
    I2C_DR(b) = reg;
    if (!i2c_wait_sr1(I2C_SR1_TXE)) {
        return i2c_fail();
    }
    I2C_DR(b) = value;
    if (!i2c_wait_sr1(I2C_SR1_BTF)) {
        return i2c_fail();
    }
    I2C_CR1(b) |= I2C_CR1_STOP;
    return true;
}

/* Two-byte read (RM0008 26.3.3, reception of 2 bytes: POS set and ACK cleared before ADDR is cleared). */
static bool i2c_read2(uint8_t reg, uint8_t out[2])
{
    uint32_t b = I2C2_BASE;
    if (!i2c_start_addr((uint8_t)(MPU_ADDR << 1))) {
        return i2c_fail();
    }
    (void)I2C_SR1(b);
    (void)I2C_SR2(b);
    I2C_DR(b) = reg;
    if (!i2c_wait_sr1(I2C_SR1_BTF)) {
        return i2c_fail();
    }
    if (!i2c_start_addr((uint8_t)((MPU_ADDR << 1) | 1u))) {
        return i2c_fail();
    }
    I2C_CR1(b) = (I2C_CR1(b) & ~I2C_CR1_ACK) | I2C_CR1_POS;
    (void)I2C_SR1(b);
    (void)I2C_SR2(b);
    bool ok = i2c_wait_sr1(I2C_SR1_BTF);
    I2C_CR1(b) |= I2C_CR1_STOP;
    out[0] = (uint8_t)I2C_DR(b);
    out[1] = (uint8_t)I2C_DR(b);
    I2C_CR1(b) = (I2C_CR1(b) & ~I2C_CR1_POS) | I2C_CR1_ACK;
    return ok;
}

bool board_gyro_init(void)
{
    i2c_init();
    uint8_t who[2];
    if (!i2c_read2(0x75, who) || who[0] != MPU_ADDR) {      /* WHO_AM_I */
        return false;
    }
    return i2c_write_reg(0x6B, 0x01)        /* PWR_MGMT_1: wake, clock from the X gyro PLL */
           && i2c_write_reg(0x1A, 0x03)     /* CONFIG: 44 Hz low-pass */
           && i2c_write_reg(0x1B, 0x00);    /* GYRO_CONFIG: +-250 deg/s, 131 LSB per deg/s */
}

bool board_gyro_read_z(int16_t *mrad_s)
{
    uint8_t b[2];
    if (!i2c_read2(0x47, b)) {              /* GYRO_ZOUT_H, GYRO_ZOUT_L */
        return false;
    }
    int16_t raw = (int16_t)((b[0] << 8) | b[1]);
    /* 1 LSB = 1/131 deg/s = 0.13323 mrad/s */
    float v = (float)raw * 0.1332312f;
    *mrad_s = (int16_t)(v >= 0.0f ? v + 0.5f : v - 0.5f);
    return true;
}

bool board_latch_sensed(void)
{
    return (GPIO_IDR(GPIOB_BASE) & (1u << LATCH_IN_PIN)) == 0u;
}

void board_led(bool on)
{
    gpio_set(GPIOC_BASE, LED_PIN, !on);
}

bool board_reset_was_iwdg(void)
{
    bool iwdg = (RCC_CSR & RCC_CSR_IWDGRSTF) != 0u;
    RCC_CSR |= RCC_CSR_RMVF;
    return iwdg;
}

uint32_t board_device_id(void)
{
    return REG32(UID_BASE) ^ REG32(UID_BASE + 4u) ^ REG32(UID_BASE + 8u);
}

void board_iwdg_start(void)
{
    IWDG_KR = 0x5555u;      /* unlock PR and RLR */
    IWDG_PR = 2u;           /* LSI 40 kHz / 16 = 2.5 kHz */
    IWDG_RLR = 250u;        /* 100 ms (67..133 ms over the LSI's 30..60 kHz) */
    IWDG_KR = 0xAAAAu;
    IWDG_KR = 0xCCCCu;      /* start */
}

void board_iwdg_kick(void)
{
    IWDG_KR = 0xAAAAu;
}

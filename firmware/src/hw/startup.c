/* Reset handler and vector table for the STM32F103C8 (medium density, 43 peripheral interrupts). */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern int main(void);

void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void);
void USART1_IRQHandler(void);

void Reset_Handler(void)
{
    uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0u;
    }
    main();
    for (;;) {
    }
}

void Default_Handler(void)
{
    /* An unexpected interrupt or a fault: stop here; the IWDG resets the MCU. */
    for (;;) {
    }
}

typedef void (*vector_t)(void);

__attribute__((section(".isr_vector"), used)) static const vector_t vectors[16 + 43] = {
    [0] = (vector_t)(uintptr_t)&_estack,
    [1] = Reset_Handler,
    [2] = Default_Handler,      /* NMI */
    [3] = Default_Handler,      /* HardFault */
    [4] = Default_Handler,      /* MemManage */
    [5] = Default_Handler,      /* BusFault */
    [6] = Default_Handler,      /* UsageFault */
    [11] = Default_Handler,     /* SVCall */
    [12] = Default_Handler,     /* DebugMonitor */
    [14] = Default_Handler,     /* PendSV */
    [15] = SysTick_Handler,
    [16 + 37] = USART1_IRQHandler,
};

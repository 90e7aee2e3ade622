/* Reset and the vector table of the Cortex-M3 (MPS2 AN385): copy .data, zero .bss, run main.
 * Unused exceptions spin, so a fault ends in a watchdog reset, which the host sees as a node
 * reset (a BOOTED heartbeat). */
#include <stdint.h>

extern uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end, __stack_top;
extern int main(void);

void uart0_rx_isr(void);
void uart0_tx_isr(void);
void uart1_tx_isr(void);
void timer0_isr(void);
void timer1_isr(void);

void reset_handler(void);
static void spin(void) {
  for (;;) {
  }
}

void reset_handler(void) {
  uint32_t* src = &__data_load;
  uint32_t* dst = &__data_start;
  while (dst < &__data_end) *dst++ = *src++;
  for (dst = &__bss_start; dst < &__bss_end;) *dst++ = 0;
  main();
  spin();
}

typedef void (*vector_t)(void);

__attribute__((section(".vectors"), used)) static const vector_t vectors[16 + 32] = {
    (vector_t)(uintptr_t)&__stack_top,
    reset_handler,
    spin, /* NMI: the watchdog's first time-out; its second resets the board */
    spin, /* HardFault */
    spin, /* MemManage */
    spin, /* BusFault */
    spin, /* UsageFault */
    0,
    0,
    0,
    0,
    spin, /* SVCall */
    spin, /* DebugMonitor */
    0,
    spin, /* PendSV */
    spin, /* SysTick */
    /* IRQ 0..31 */
    uart0_rx_isr,
    uart0_tx_isr,
    spin,
    uart1_tx_isr,
    spin,
    spin,
    spin,
    spin,
    timer0_isr,
    timer1_isr,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
    spin,
};

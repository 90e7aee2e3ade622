/* The Arm CMSDK peripherals of the MPS2 AN385 FPGA image (Arm DDI0479, AN385) and the few
 * Cortex-M3 core registers the board layer uses. Only what board.c touches. */
#ifndef ARDS_CMSDK_H
#define ARDS_CMSDK_H

#include <stdint.h>

#define REG32(addr) (*(volatile uint32_t*)(addr))

/* APB UART: a one-byte transmit and receive buffer, an interrupt per byte. */
#define UART0_BASE 0x40004000u /* the node's link (QEMU -serial #1) */
#define UART1_BASE 0x40005000u /* debug statistics (QEMU -serial #2) */
#define UART_DATA(b) REG32((b) + 0x000u)
#define UART_STATE(b) REG32((b) + 0x004u)
#define UART_CTRL(b) REG32((b) + 0x008u)
#define UART_INT(b) REG32((b) + 0x00Cu) /* read: status, write 1: clear */
#define UART_BAUDDIV(b) REG32((b) + 0x010u)
#define UART_STATE_TXFULL 0x1u
#define UART_STATE_RXFULL 0x2u
#define UART_CTRL_TXEN 0x01u
#define UART_CTRL_RXEN 0x02u
#define UART_CTRL_TXINT 0x04u
#define UART_CTRL_RXINT 0x08u
#define UART_INT_TX 0x1u
#define UART_INT_RX 0x2u

/* APB timer: a 32-bit down counter that interrupts when it reaches zero and reloads. */
#define TIMER0_BASE 0x40000000u /* the wake-up timer */
#define TIMER1_BASE 0x40001000u /* the free-running cycle clock */
#define TIMER_CTRL(b) REG32((b) + 0x000u)
#define TIMER_VALUE(b) REG32((b) + 0x004u)
#define TIMER_RELOAD(b) REG32((b) + 0x008u)
#define TIMER_INT(b) REG32((b) + 0x00Cu) /* read: status, write 1: clear */
#define TIMER_CTRL_EN 0x1u
#define TIMER_CTRL_IRQEN 0x8u

/* APB watchdog: interrupt (the NMI here) at the first time-out, reset at the second. */
#define WDOG_BASE 0x40008000u
#define WDOG_LOAD REG32(WDOG_BASE + 0x000u)
#define WDOG_CTRL REG32(WDOG_BASE + 0x008u)
#define WDOG_INTCLR REG32(WDOG_BASE + 0x00Cu)
#define WDOG_LOCK REG32(WDOG_BASE + 0xC00u)
#define WDOG_CTRL_INTEN 0x1u
#define WDOG_CTRL_RESEN 0x2u
#define WDOG_UNLOCK_KEY 0x1ACCE551u

/* Interrupt numbers of the AN385 (the NVIC input of each peripheral). */
enum {
  IRQ_UART0_RX = 0,
  IRQ_UART0_TX = 1,
  IRQ_UART1_RX = 2,
  IRQ_UART1_TX = 3,
  IRQ_TIMER0 = 8,
  IRQ_TIMER1 = 9
};
#define NUM_IRQS 32

#define NVIC_ISER REG32(0xE000E100u)
#define NVIC_ISPR REG32(0xE000E200u)

#endif /* ARDS_CMSDK_H */

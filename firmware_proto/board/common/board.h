/* What the portable firmware (fw_main.c) needs from a board: a 64-bit cycle clock, a one-shot
 * wake-up timer, the node's UART (interrupt driven, Transport 2 bytes), a debug UART, a
 * watchdog and a sleep that returns on any interrupt. A port to another MCU implements exactly
 * these functions (see ../PORTING.md); the node logic and the protocol library never change. */
#ifndef ARDS_BOARD_H
#define ARDS_BOARD_H

#include <stddef.h>
#include <stdint.h>

/* Core clock in Hz; board_cycles() counts at this rate. */
extern const uint32_t board_sysclk_hz;
/* A name for the boot line of the debug UART. */
extern const char board_name[];

void board_init(void);

/* Cycles since reset, never wrapping in practice (2^64 cycles). Callable from any context. */
uint64_t board_cycles(void);

/* Arms the one-shot wake-up timer to interrupt at cycle `when` (at once if it has passed).
 * Returns after arming; the interrupt only sets a flag that board_take_wake() reports. */
void board_wake_at(uint64_t when);
/* 1 and the cycle count captured in the wake-up interrupt if it fired since the last call. */
int board_take_wake(uint64_t* isr_cycles);

/* Queues bytes for the node UART; 0, or -1 (nothing queued) when the TX ring lacks room.
 * `mark`: report when the last of these bytes has left the transmitter (board_take_tx_mark). */
int board_node_uart_write(const uint8_t* data, size_t len, int mark);
int board_take_tx_mark(uint64_t* done_cycles);
/* One received byte of the node UART: 1 and *byte, or 0 when none is buffered. */
int board_node_uart_read(uint8_t* byte);

/* Debug UART (stats for the bench): queued like the node UART; dropped when full. */
void board_debug_write(const char* text);

void board_watchdog_feed(void);

/* Sleeps until an interrupt unless one of the flags above is already set (no lost wake-up). */
void board_sleep(void);

#endif /* ARDS_BOARD_H */

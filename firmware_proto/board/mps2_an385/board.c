/* board.h on the MPS2 AN385 (Cortex-M3, 25 MHz) as QEMU's mps2-an385 models it: TIMER1 is a
 * free-running cycle clock (its wrap interrupt extends it to 64 bits), TIMER0 the one-shot
 * wake-up, UART0 the node link, UART1 the debug channel, the APB watchdog resets a stuck loop.
 * The MPS2 has no ADC that QEMU models; fw_main.c reads the test waveform instead. */
#include <stdint.h>

#include "../common/board.h"
#include "../common/ring.h"
#include "cmsdk.h"

const uint32_t board_sysclk_hz = 25000000u;
const char board_name[] = "mps2-an385";

#define BAUD 115200u
#ifndef FW_WATCHDOG_MS
#define FW_WATCHDOG_MS 2000u /* NMI after 2 s without a feed, reset after 4 s; the loop runs >= 1 Hz */
#endif

static uint8_t tx_store[256];
static uint8_t rx_store[64];
static uint8_t dbg_store[512];
static ring_t tx_ring = RING_INIT(tx_store);
static ring_t rx_ring = RING_INIT(rx_store);
static ring_t dbg_ring = RING_INIT(dbg_store);
static volatile int tx_busy;
static volatile int dbg_busy;
static volatile uint32_t clock_hi; /* TIMER1 wraps */
static volatile int wake_flag;
static volatile uint64_t wake_cycles;
static volatile uint32_t mark_end; /* tx_ring.tail at which the marked bytes are all sent */
static volatile int mark_armed;
static volatile int mark_flag;
static volatile uint64_t mark_cycles;

static inline uint32_t irq_save(void) {
  uint32_t primask;
  __asm__ volatile("mrs %0, primask\n cpsid i" : "=r"(primask)::"memory");
  return primask;
}

static inline void irq_restore(uint32_t primask) {
  __asm__ volatile("msr primask, %0" ::"r"(primask) : "memory");
}

static void uart_init(uint32_t base, uint32_t ctrl) {
  UART_BAUDDIV(base) = board_sysclk_hz / BAUD;
  UART_CTRL(base) = ctrl;
}

void board_init(void) {
  /* Watchdog first: a hang during the rest of the start is caught too. */
  WDOG_LOCK = WDOG_UNLOCK_KEY;
  WDOG_LOAD = FW_WATCHDOG_MS * (board_sysclk_hz / 1000u);
  WDOG_CTRL = WDOG_CTRL_INTEN | WDOG_CTRL_RESEN;
  WDOG_LOCK = 0;

  TIMER_CTRL(TIMER1_BASE) = 0;
  TIMER_RELOAD(TIMER1_BASE) = 0xFFFFFFFFu;
  TIMER_VALUE(TIMER1_BASE) = 0xFFFFFFFFu;
  TIMER_INT(TIMER1_BASE) = 1u;
  TIMER_CTRL(TIMER1_BASE) = TIMER_CTRL_EN | TIMER_CTRL_IRQEN;
  TIMER_CTRL(TIMER0_BASE) = 0;
  TIMER_INT(TIMER0_BASE) = 1u;

  uart_init(UART0_BASE, UART_CTRL_TXEN | UART_CTRL_RXEN | UART_CTRL_TXINT | UART_CTRL_RXINT);
  uart_init(UART1_BASE, UART_CTRL_TXEN | UART_CTRL_TXINT);
  NVIC_ISER = (1u << IRQ_UART0_RX) | (1u << IRQ_UART0_TX) | (1u << IRQ_UART1_TX) | (1u << IRQ_TIMER0) |
              (1u << IRQ_TIMER1);
}

/* ---- clock and wake-up ------------------------------------------------------------------- */

uint64_t board_cycles(void) {
  uint32_t primask = irq_save();
  uint32_t hi = clock_hi;
  uint32_t v = TIMER_VALUE(TIMER1_BASE);
  if (TIMER_INT(TIMER1_BASE) & 1u) { /* wrapped, not yet counted: re-read after the wrap */
    v = TIMER_VALUE(TIMER1_BASE);
    ++hi;
  }
  irq_restore(primask);
  return ((uint64_t)hi << 32) | (0xFFFFFFFFu - v);
}

void timer1_isr(void) {
  TIMER_INT(TIMER1_BASE) = 1u;
  clock_hi = clock_hi + 1u;
}

void board_wake_at(uint64_t when) {
  uint64_t now = board_cycles();
  uint64_t delay = when > now ? when - now : 1u;
  if (delay > 0xFFFFFFFFu) delay = 0xFFFFFFFFu;
  TIMER_CTRL(TIMER0_BASE) = 0;
  TIMER_INT(TIMER0_BASE) = 1u;
  TIMER_RELOAD(TIMER0_BASE) = (uint32_t)delay;
  TIMER_VALUE(TIMER0_BASE) = (uint32_t)delay;
  TIMER_CTRL(TIMER0_BASE) = TIMER_CTRL_EN | TIMER_CTRL_IRQEN;
}

void timer0_isr(void) {
  wake_cycles = board_cycles();
  TIMER_CTRL(TIMER0_BASE) = 0; /* one shot: the loop arms the next event */
  TIMER_INT(TIMER0_BASE) = 1u;
  wake_flag = 1;
}

int board_take_wake(uint64_t* isr_cycles) {
  uint32_t primask = irq_save();
  int fired = wake_flag;
  if (fired) *isr_cycles = wake_cycles;
  wake_flag = 0;
  irq_restore(primask);
  return fired;
}

/* ---- UARTs --------------------------------------------------------------------------------- */

/* Called with interrupts masked: start a transmission when the transmitter is idle. */
static void kick(uint32_t base, ring_t* ring, volatile int* busy) {
  if (!*busy && ring_used(ring)) {
    *busy = 1;
    UART_DATA(base) = ring_get(ring);
  }
}

int board_node_uart_write(const uint8_t* data, size_t len, int mark) {
  size_t i;
  uint32_t primask = irq_save();
  if (ring_free(&tx_ring) < len) {
    irq_restore(primask);
    return -1;
  }
  for (i = 0; i < len; ++i) ring_put(&tx_ring, data[i]);
  if (mark && !mark_armed) { /* one measurement at a time; the bytes go out either way */
    mark_end = tx_ring.head;
    mark_armed = 1;
  }
  kick(UART0_BASE, &tx_ring, &tx_busy);
  irq_restore(primask);
  return 0;
}

void uart0_tx_isr(void) {
  UART_INT(UART0_BASE) = UART_INT_TX; /* the byte written last has left the transmitter */
  if (mark_armed && tx_ring.tail == mark_end) {
    mark_cycles = board_cycles();
    mark_armed = 0;
    mark_flag = 1;
  }
  tx_busy = 0;
  kick(UART0_BASE, &tx_ring, &tx_busy);
}

int board_take_tx_mark(uint64_t* done_cycles) {
  uint32_t primask = irq_save();
  int done = mark_flag;
  if (done) *done_cycles = mark_cycles;
  mark_flag = 0;
  irq_restore(primask);
  return done;
}

void uart0_rx_isr(void) {
  UART_INT(UART0_BASE) = UART_INT_RX;
  while (UART_STATE(UART0_BASE) & UART_STATE_RXFULL) {
    uint8_t b = (uint8_t)UART_DATA(UART0_BASE);
    if (ring_free(&rx_ring)) ring_put(&rx_ring, b); /* else dropped: the COBS framing resyncs */
  }
}

int board_node_uart_read(uint8_t* byte) {
  if (!ring_used(&rx_ring)) return 0;
  *byte = ring_get(&rx_ring);
  return 1;
}

void board_debug_write(const char* text) {
  uint32_t primask = irq_save();
  for (; *text && ring_free(&dbg_ring); ++text) ring_put(&dbg_ring, (uint8_t)*text);
  kick(UART1_BASE, &dbg_ring, &dbg_busy);
  irq_restore(primask);
}

void uart1_tx_isr(void) {
  UART_INT(UART1_BASE) = UART_INT_TX;
  dbg_busy = 0;
  kick(UART1_BASE, &dbg_ring, &dbg_busy);
}

/* ---- watchdog and sleep ------------------------------------------------------------------- */

void board_watchdog_feed(void) {
  WDOG_LOCK = WDOG_UNLOCK_KEY;
  WDOG_INTCLR = 1u; /* clears the interrupt and reloads the counter */
  WDOG_LOCK = 0;
}

void board_sleep(void) {
  __asm__ volatile("cpsid i" ::: "memory");
  if (!wake_flag && !mark_flag && !ring_used(&rx_ring)) __asm__ volatile("wfi" ::: "memory");
  __asm__ volatile("cpsie i" ::: "memory");
}

/* The sensor-node firmware's main loop, portable across boards (board.h): the reference node
 * logic (src/node.c) behind its HAL, fed by the node UART in Transport 2 of PROTOCOL.md.
 *
 * Timing: the wake-up timer is armed for the node's next event (ards_node_next_event_us: the
 * next sample slot, or the heartbeat), so it interrupts once per slot at the configured rate and
 * follows START/SET_RATE at once; the slot schedule itself stays in node.c. The node runs in
 * this loop only, never in an interrupt: node.c is not reentrant, and the interrupts only move
 * bytes and capture cycle counts.
 *
 * Jitter (for bench/firmware.py): for every SAMPLE the loop knows the cycle of its slot (from
 * the frame's t_us), the wake-up interrupt's entry and the moment its last byte left the UART;
 * the debug UART reports the running statistics once a second. */
#include <stdint.h>

#include "ards_fw/node.h"
#include "board.h"
#include "waveform.h"

#ifndef FW_NODE_ID
#define FW_NODE_ID 1u
#endif
#ifndef FW_RATE_HZ
#define FW_RATE_HZ 128u
#endif

typedef struct {
  uint32_t n;
  uint32_t min;
  uint32_t max;
  uint64_t sum;
  uint64_t sumsq;
} stat_t;

static ards_node_t node;
static ards_uart_rx_t rx;
static uint64_t last_us;    /* the last micros() given to the node, unwrapped */
static uint64_t us_base;    /* node time 0 on the board's microsecond clock */
static uint32_t cyc_per_us; /* board_sysclk_hz / 1e6 */
static uint64_t last_isr;   /* cycle count at the entry of the last wake-up interrupt */
static uint64_t armed_for;  /* the cycle the wake-up timer was armed for */
static uint32_t uart_rx_errors;
static uint32_t tx_drops;
static struct {
  int pending;
  uint64_t slot_cyc; /* the sample's slot on the cycle clock */
  uint64_t isr_cyc;  /* the wake-up interrupt that led to it, or 0 */
} mark;
static stat_t st_irq;      /* wake-up due -> interrupt entry */
static stat_t st_wire;     /* slot -> last byte of its SAMPLE off the UART */
static stat_t st_isr_wire; /* interrupt entry -> last byte off the UART */

static void stat_add(stat_t* s, uint64_t v64) {
  uint32_t v = v64 > 0xFFFFFFFFu ? 0xFFFFFFFFu : (uint32_t)v64;
  if (s->n == 0 || v < s->min) s->min = v;
  if (v > s->max) s->max = v;
  ++s->n;
  s->sum += v;
  s->sumsq += (uint64_t)v * v;
}

/* ---- the node's HAL ---------------------------------------------------------------------- */

static uint32_t hal_micros(void* user) {
  (void)user;
  last_us = board_cycles() / cyc_per_us;
  return (uint32_t)last_us;
}

static int hal_read_adc(void* user, int16_t* raw, int* saturated) {
  (void)user;
  *raw = waveform_counts(board_cycles() / cyc_per_us - us_base, saturated);
  return 0;
}

static int hal_send_frame(void* user, const ards_can_frame_t* frame) {
  uint8_t packet[ARDS_UART_PACKET_MAX];
  int len = ards_uart_encode(frame, packet, sizeof(packet));
  int is_sample = (frame->id >> 7) == ARDS_FN_SAMPLE;
  int measure = is_sample && !mark.pending;
  (void)user;
  if (len < 0) return -1;
  if (board_node_uart_write(packet, (size_t)len, measure) != 0) {
    ++tx_drops;
    return -1;
  }
  if (measure) {
    /* The slot time: the frame's 24-bit t_us extended against the node's clock. */
    uint32_t t24 =
        (uint32_t)frame->data[2] | ((uint32_t)frame->data[3] << 8) | ((uint32_t)frame->data[4] << 16);
    uint64_t slot_us = node.now_us - ((node.now_us - t24) & 0xFFFFFFu);
    mark.pending = 1;
    mark.slot_cyc = (us_base + slot_us) * cyc_per_us;
    mark.isr_cyc = last_isr >= mark.slot_cyc ? last_isr : 0;
  }
  return 0;
}

/* ---- debug report -------------------------------------------------------------------------- */

static char* put_text(char* p, const char* s) {
  while (*s) *p++ = *s++;
  return p;
}

static char* put_u64(char* p, uint64_t v) {
  char digits[20];
  int n = 0;
  do {
    digits[n++] = (char)('0' + (int)(v % 10u));
    v /= 10u;
  } while (v);
  while (n) *p++ = digits[--n];
  return p;
}

static char* put_field(char* p, const char* key, uint64_t v) {
  p = put_text(p, " ");
  p = put_text(p, key);
  p = put_text(p, "=");
  return put_u64(p, v);
}

static char* put_stat(char* p, const char* key, const stat_t* s) {
  char name[24];
  static const char* const parts[] = {"_n", "_min", "_max", "_sum", "_sumsq"};
  const uint64_t values[] = {s->n, s->min, s->max, s->sum, s->sumsq};
  int i;
  for (i = 0; i < 5; ++i) {
    char* q = put_text(name, key);
    q = put_text(q, parts[i]);
    *q = 0;
    p = put_field(p, name, values[i]);
  }
  return p;
}

static void report(void) {
  static char line[400];
  char* p = put_text(line, "ardsfw stats");
  p = put_field(p, "cycles", board_cycles());
  p = put_field(p, "node_us", node.now_us);
  p = put_field(p, "rate_hz", ards_node_rate_hz(&node));
  p = put_field(p, "samples", ards_node_samples_sent(&node));
  p = put_field(p, "slots_lost", ards_node_slots_lost(&node));
  p = put_field(p, "tx_drops", tx_drops);
  p = put_field(p, "rx_errors", uart_rx_errors + node.rx_errors);
  p = put_stat(p, "irq", &st_irq);
  p = put_stat(p, "isr_wire", &st_isr_wire);
  p = put_stat(p, "wire", &st_wire);
  p = put_text(p, "\n");
  *p = 0;
  board_debug_write(line);
}

static void boot_line(void) {
  static char line[160];
  char* p = put_text(line, "ardsfw boot board=");
  p = put_text(p, board_name);
  p = put_field(p, "sysclk_hz", board_sysclk_hz);
  p = put_field(p, "node", FW_NODE_ID);
  p = put_field(p, "rate_hz", FW_RATE_HZ);
  p = put_field(p, "proto", ARDS_PROTO_VERSION);
  p = put_text(p, "\n");
  *p = 0;
  board_debug_write(line);
}

/* ---- main loop ---------------------------------------------------------------------------- */

int main(void) {
  ards_node_hal_t hal;
  ards_can_frame_t frame;
  uint64_t next_report;
  board_init();
  cyc_per_us = board_sysclk_hz / 1000000u;
  hal.read_adc = hal_read_adc;
  hal.send_frame = hal_send_frame;
  hal.micros = hal_micros;
  hal.user = 0;
  ards_uart_rx_init(&rx);
  ards_node_init(&node, &hal, (uint8_t)FW_NODE_ID, (uint16_t)FW_RATE_HZ);
  us_base = last_us; /* node time 0 is the micros() that ards_node_init read */
  boot_line();
  next_report = board_cycles() + board_sysclk_hz;
  for (;;) {
    uint8_t byte;
    uint64_t cyc;
    uint64_t next;
    board_watchdog_feed();
#ifdef FW_TEST_HANG_AFTER_S
    /* Test images only: the loop hangs (interrupts still run), so the watchdog must reset. */
    if (board_cycles() >= (uint64_t)FW_TEST_HANG_AFTER_S * board_sysclk_hz) {
      for (;;) __asm__ volatile("" ::: "memory");
    }
#endif
    while (board_node_uart_read(&byte)) {
      int rc = ards_uart_rx_feed(&rx, byte, &frame);
      if (rc == 1) {
        ards_node_receive(&node, &frame);
      } else if (rc < 0) {
        ++uart_rx_errors;
      }
    }
    if (board_take_wake(&cyc)) {
      last_isr = cyc;
      stat_add(&st_irq, cyc > armed_for ? cyc - armed_for : 0);
    }
    ards_node_poll(&node);
    if (board_take_tx_mark(&cyc) && mark.pending) {
      stat_add(&st_wire, cyc - mark.slot_cyc);
      if (mark.isr_cyc) stat_add(&st_isr_wire, cyc - mark.isr_cyc);
      mark.pending = 0;
    }
    if (board_cycles() >= next_report) {
      report();
      next_report += board_sysclk_hz;
    }
    next = (us_base + ards_node_next_event_us(&node)) * cyc_per_us;
    if (next_report < next) next = next_report;
    armed_for = next;
    board_wake_at(next);
    board_sleep();
  }
}

/* The reference sensor-node logic behind a small HAL (see PROTOCOL.md, "Node behaviour").
 *
 * The firmware main loop calls ards_node_poll() often (at least once per sample period) and
 * ards_node_receive() for every CAN frame it receives. All state lives in ards_node_t, so two
 * nodes can run side by side (tests, the emulator). No heap, no blocking. */
#ifndef ARDS_FW_NODE_H
#define ARDS_FW_NODE_H

#include <stddef.h>
#include <stdint.h>

#include "ards_fw/proto.h"

#ifdef __cplusplus
extern "C" {
#endif

#define ARDS_FW_VERSION_MAJOR 1u
#define ARDS_FW_VERSION_MINOR 0u
#define ARDS_NODE_FAULT_AFTER_ERRORS 3u
#define ARDS_NODE_TARE_WINDOW 8u

typedef struct {
  /* Read one conversion: 0 and *raw on success, non-zero on an ADC error. *saturated is set to
   * non-zero when the reading is at the ADC's full scale. */
  int (*read_adc)(void* user, int16_t* raw, int* saturated);
  /* Queue one frame for transmission: 0 on success (a failure is counted, not retried). */
  int (*send_frame)(void* user, const ards_can_frame_t* frame);
  /* Free-running microsecond clock; may wrap at 2^32. */
  uint32_t (*micros)(void* user);
  void* user;
} ards_node_hal_t;

typedef struct {
  ards_node_hal_t hal;
  uint8_t node_id;
  uint8_t state; /* ARDS_STATE_* */
  uint16_t rate_hz;
  uint64_t now_us; /* the HAL clock extended past its 32-bit wrap */
  uint32_t last_micros;
  uint64_t start_us; /* slot k is at start_us + k * 1e6 / rate_hz */
  uint64_t slot;     /* the last slot handled */
  uint16_t seq_next; /* the sequence number of the next slot */
  uint64_t next_heartbeat_us;
  uint8_t booted; /* the BOOTED flag is still to be sent */
  uint8_t heartbeat_due;
  uint8_t first_pending; /* the next sample carries FIRST */
  uint8_t gap_pending;   /* the next sample carries GAP_BEFORE */
  uint8_t adc_fault;
  uint8_t consecutive_errors;
  uint8_t error_count; /* saturating */
  uint8_t tare_set;
  int16_t history[ARDS_NODE_TARE_WINDOW];
  uint8_t history_len;
  uint8_t history_pos;
  uint32_t samples_sent;
  uint32_t slots_lost;
  uint32_t tx_errors;
  uint32_t rx_errors;
} ards_node_t;

/* Starts the node IDLE at rate_hz (clamped to 1..1000); the first poll sends a BOOTED heartbeat. */
void ards_node_init(ards_node_t* node, const ards_node_hal_t* hal, uint8_t node_id, uint16_t rate_hz);
/* Samples when a slot is due and sends the heartbeat; never blocks. */
void ards_node_poll(ards_node_t* node);
/* Handles a received frame: commands addressed to this node (or to node 0) are answered. */
void ards_node_receive(ards_node_t* node, const ards_can_frame_t* frame);
/* The node time (extended microseconds) of the next slot or heartbeat, whichever comes first. */
uint64_t ards_node_next_event_us(const ards_node_t* node);

/* For bindings that cannot see the struct layout (the Python emulator loads this library). */
size_t ards_node_sizeof(void);
uint32_t ards_node_samples_sent(const ards_node_t* node);
uint32_t ards_node_slots_lost(const ards_node_t* node);
uint8_t ards_node_state(const ards_node_t* node);
uint16_t ards_node_rate_hz(const ards_node_t* node);

#ifdef __cplusplus
}
#endif

#endif /* ARDS_FW_NODE_H */

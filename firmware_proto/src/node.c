/* Reference sensor-node logic (PROTOCOL.md, "Node behaviour"). */
#include "ards_fw/node.h"

#include <string.h>

#define US_PER_S 1000000ull

static void update_clock(ards_node_t* node) {
  uint32_t m = node->hal.micros(node->hal.user);
  node->now_us += (uint32_t)(m - node->last_micros); /* unsigned difference survives the wrap */
  node->last_micros = m;
}

static uint16_t clamp_rate(uint32_t rate_hz) {
  if (rate_hz < ARDS_RATE_MIN_HZ) return (uint16_t)ARDS_RATE_MIN_HZ;
  if (rate_hz > ARDS_RATE_MAX_HZ) return (uint16_t)ARDS_RATE_MAX_HZ;
  return (uint16_t)rate_hz;
}

static void send(ards_node_t* node, const ards_can_frame_t* frame) {
  if (node->hal.send_frame(node->hal.user, frame) != 0) ++node->tx_errors;
}

static void restart_schedule(ards_node_t* node) {
  node->start_us = node->now_us;
  node->slot = 0;
  node->first_pending = 1;
}

void ards_node_init(ards_node_t* node, const ards_node_hal_t* hal, uint8_t node_id, uint16_t rate_hz) {
  if (node == NULL || hal == NULL) return;
  memset(node, 0, sizeof(*node));
  node->hal = *hal;
  node->node_id = (node_id >= 1u && node_id <= ARDS_NODE_ID_MAX) ? node_id : 1u;
  node->rate_hz = clamp_rate(rate_hz);
  node->state = ARDS_STATE_IDLE;
  node->last_micros = hal->micros(hal->user);
  node->now_us = 0; /* node time counts from reset */
  node->booted = 1;
  node->heartbeat_due = 1;
}

static void send_heartbeat(ards_node_t* node) {
  ards_heartbeat_t hb;
  ards_can_frame_t frame;
  hb.proto_version = (uint8_t)ARDS_PROTO_VERSION;
  hb.fw_version = (uint8_t)((ARDS_FW_VERSION_MAJOR << 4) | ARDS_FW_VERSION_MINOR);
  hb.state = node->state;
  hb.flags = (uint8_t)((node->booted ? ARDS_HB_BOOTED : 0) | (node->adc_fault ? ARDS_HB_ADC_FAULT : 0) |
                       (node->tare_set ? ARDS_HB_TARE_SET : 0));
  hb.error_count = node->error_count;
  hb.rate_hz = node->rate_hz;
  hb.uptime_s = (uint16_t)((node->now_us / US_PER_S) & 0xFFFFu);
  if (ards_encode_heartbeat(node->node_id, &hb, &frame) == ARDS_OK) send(node, &frame);
  node->booted = 0;
  node->heartbeat_due = 0;
}

static void lose_slot(ards_node_t* node) {
  ++node->seq_next;
  ++node->slots_lost;
  node->gap_pending = 1;
}

static void sample_slot(ards_node_t* node) {
  int16_t raw = 0;
  int saturated = 0;
  ards_sample_t s;
  ards_can_frame_t frame;
  uint64_t t_slot = node->start_us + (node->slot * US_PER_S) / node->rate_hz;
  if (node->hal.read_adc(node->hal.user, &raw, &saturated) != 0) {
    if (node->error_count < 255u) ++node->error_count;
    if (node->consecutive_errors < 255u) ++node->consecutive_errors;
    node->adc_fault = 1;
    lose_slot(node);
    if (node->state == ARDS_STATE_RUNNING && node->consecutive_errors >= ARDS_NODE_FAULT_AFTER_ERRORS) {
      node->state = ARDS_STATE_FAULT;
      node->heartbeat_due = 1;
    }
    return;
  }
  node->consecutive_errors = 0;
  node->adc_fault = 0;
  if (node->state == ARDS_STATE_FAULT) {
    node->state = ARDS_STATE_RUNNING;
    node->heartbeat_due = 1;
  }
  node->history[node->history_pos] = raw;
  node->history_pos = (uint8_t)((node->history_pos + 1u) % ARDS_NODE_TARE_WINDOW);
  if (node->history_len < ARDS_NODE_TARE_WINDOW) ++node->history_len;
  s.seq = node->seq_next++;
  s.t_us = (uint32_t)(t_slot & 0xFFFFFFu);
  s.raw = raw;
  s.flags =
      (uint8_t)((saturated ? ARDS_SAMPLE_SATURATED : 0) | (node->gap_pending ? ARDS_SAMPLE_GAP_BEFORE : 0) |
                (node->first_pending ? ARDS_SAMPLE_FIRST : 0));
  node->gap_pending = 0;
  node->first_pending = 0;
  if (ards_encode_sample(node->node_id, &s, &frame) == ARDS_OK) {
    send(node, &frame);
    ++node->samples_sent;
  }
}

void ards_node_poll(ards_node_t* node) {
  if (node == NULL) return;
  update_clock(node);
  if (node->state != ARDS_STATE_IDLE) {
    uint64_t due = ((node->now_us - node->start_us) * node->rate_hz) / US_PER_S;
    if (due > node->slot) {
      /* Late by whole slots: they are lost (their numbers are consumed), never back-filled. */
      while (node->slot + 1u < due) {
        ++node->slot;
        lose_slot(node);
      }
      node->slot = due;
      sample_slot(node);
    }
  }
  if (node->heartbeat_due || node->now_us >= node->next_heartbeat_us) {
    send_heartbeat(node);
    node->next_heartbeat_us += US_PER_S;
    if (node->next_heartbeat_us <= node->now_us) node->next_heartbeat_us = node->now_us + US_PER_S;
  }
}

static void send_ack(ards_node_t* node, uint8_t command, uint8_t token, uint8_t result, int32_t value) {
  ards_ack_t ack;
  ards_can_frame_t frame;
  ack.command = command;
  ack.token = token;
  ack.result = result;
  ack.proto_version = (uint8_t)ARDS_PROTO_VERSION;
  ack.value = value;
  if (ards_encode_ack(node->node_id, &ack, &frame) == ARDS_OK) send(node, &frame);
}

static int32_t tare_reference(const ards_node_t* node) {
  int32_t sum = 0;
  uint8_t i;
  int32_t n = node->history_len;
  for (i = 0; i < node->history_len; ++i) sum += node->history[i];
  /* Round half away from zero. */
  return sum >= 0 ? (sum + n / 2) / n : -((-sum + n / 2) / n);
}

void ards_node_receive(ards_node_t* node, const ards_can_frame_t* frame) {
  ards_message_t msg;
  const ards_command_t* cmd;
  int rc;
  uint8_t fn;
  uint8_t dest;
  if (node == NULL || frame == NULL) return;
  update_clock(node);
  fn = (uint8_t)((frame->id >> 7) & 0x0Fu);
  dest = (uint8_t)(frame->id & 0x7Fu);
  if (frame->id > 0x7FFu || fn != ARDS_FN_COMMAND || (dest != 0 && dest != node->node_id)) {
    return; /* not for us: other nodes' traffic, or our own frames echoed back */
  }
  rc = ards_decode(frame, &msg);
  if (rc != ARDS_OK) {
    ++node->rx_errors;
    if (rc == ARDS_ERR_RANGE && frame->dlc == ARDS_CAN_DLC && frame->data[0] != 0 && frame->data[3] == 0) {
      send_ack(node, frame->data[0], frame->data[1], ARDS_RESULT_UNKNOWN_COMMAND, 0);
    }
    return;
  }
  cmd = &msg.u.command;
  if (cmd->proto_version != ARDS_PROTO_VERSION) {
    send_ack(node, cmd->command, cmd->token, ARDS_RESULT_BAD_VERSION, 0);
    return;
  }
  switch (cmd->command) {
    case ARDS_CMD_PING:
      send_ack(node, cmd->command, cmd->token, ARDS_RESULT_OK, (int32_t)(node->now_us & 0x7FFFFFFFu));
      break;
    case ARDS_CMD_START:
      if (cmd->arg != 0 && (cmd->arg < ARDS_RATE_MIN_HZ || cmd->arg > ARDS_RATE_MAX_HZ)) {
        send_ack(node, cmd->command, cmd->token, ARDS_RESULT_BAD_ARG, 0);
        break;
      }
      if (node->state == ARDS_STATE_IDLE || (cmd->arg != 0 && cmd->arg != node->rate_hz)) {
        if (cmd->arg != 0) node->rate_hz = (uint16_t)cmd->arg;
        if (node->state == ARDS_STATE_IDLE) node->state = ARDS_STATE_RUNNING;
        node->consecutive_errors = 0;
        restart_schedule(node);
        node->heartbeat_due = 1;
      }
      send_ack(node, cmd->command, cmd->token, ARDS_RESULT_OK, node->rate_hz);
      break;
    case ARDS_CMD_STOP:
      if (node->state != ARDS_STATE_IDLE) node->heartbeat_due = 1;
      node->state = ARDS_STATE_IDLE;
      send_ack(node, cmd->command, cmd->token, ARDS_RESULT_OK, 0);
      break;
    case ARDS_CMD_SET_RATE:
      if (cmd->arg < ARDS_RATE_MIN_HZ || cmd->arg > ARDS_RATE_MAX_HZ) {
        send_ack(node, cmd->command, cmd->token, ARDS_RESULT_BAD_ARG, 0);
        break;
      }
      node->rate_hz = (uint16_t)cmd->arg;
      if (node->state != ARDS_STATE_IDLE) restart_schedule(node);
      node->heartbeat_due = 1;
      send_ack(node, cmd->command, cmd->token, ARDS_RESULT_OK, node->rate_hz);
      break;
    default: /* ARDS_CMD_TARE; the decoder accepted only known commands */
      if (node->history_len == 0) {
        send_ack(node, cmd->command, cmd->token, ARDS_RESULT_BAD_STATE, 0);
        break;
      }
      node->tare_set = 1;
      send_ack(node, cmd->command, cmd->token, ARDS_RESULT_OK, tare_reference(node));
      break;
  }
}

uint64_t ards_node_next_event_us(const ards_node_t* node) {
  uint64_t next;
  if (node == NULL) return 0;
  next = node->heartbeat_due ? node->now_us : node->next_heartbeat_us;
  if (node->state != ARDS_STATE_IDLE) {
    /* The first time at which floor(elapsed * rate / 1e6) reaches slot + 1. */
    uint64_t slot_us = node->start_us + ((node->slot + 1u) * US_PER_S + node->rate_hz - 1u) / node->rate_hz;
    if (slot_us < next) next = slot_us;
  }
  return next;
}

size_t ards_node_sizeof(void) { return sizeof(ards_node_t); }
uint32_t ards_node_samples_sent(const ards_node_t* node) { return node ? node->samples_sent : 0; }
uint32_t ards_node_slots_lost(const ards_node_t* node) { return node ? node->slots_lost : 0; }
uint8_t ards_node_state(const ards_node_t* node) { return node ? node->state : 0; }
uint16_t ards_node_rate_hz(const ards_node_t* node) { return node ? node->rate_hz : 0; }

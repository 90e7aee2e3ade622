/* ARDS sensor-node protocol, version 1 (see PROTOCOL.md). */
#include "ards_fw/proto.h"

#include <string.h>

static void put_u16(uint8_t* p, uint16_t v) {
  p[0] = (uint8_t)(v & 0xFFu);
  p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t* p, uint32_t v) {
  p[0] = (uint8_t)(v & 0xFFu);
  p[1] = (uint8_t)((v >> 8) & 0xFFu);
  p[2] = (uint8_t)((v >> 16) & 0xFFu);
  p[3] = (uint8_t)(v >> 24);
}

static uint16_t get_u16(const uint8_t* p) { return (uint16_t)(p[0] | (p[1] << 8)); }

static uint32_t get_u32(const uint8_t* p) {
  return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

/* Two's complement without implementation-defined conversions. */
static int16_t as_i16(uint16_t v) { return v < 0x8000u ? (int16_t)v : (int16_t)(-(int32_t)(0x10000u - v)); }

static int32_t as_i32(uint32_t v) {
  return v < 0x80000000u ? (int32_t)v : (int32_t)(-(int64_t)(0x100000000ull - (uint64_t)v));
}

static uint16_t from_i16(int16_t v) { return (uint16_t)(v < 0 ? 0x10000 + (int32_t)v : v); }

static uint32_t from_i32(int32_t v) { return v < 0 ? (uint32_t)(0x100000000ll + (int64_t)v) : (uint32_t)v; }

const char* ards_status_name(int status) {
  switch (status) {
    case ARDS_OK:
      return "ok";
    case ARDS_ERR_NULL:
      return "null pointer";
    case ARDS_ERR_DLC:
      return "wrong data length";
    case ARDS_ERR_ID:
      return "bad identifier";
    case ARDS_ERR_RESERVED:
      return "reserved bits set";
    case ARDS_ERR_RANGE:
      return "value out of range";
    case ARDS_ERR_COBS:
      return "broken COBS coding";
    case ARDS_ERR_LENGTH:
      return "bad packet length";
    case ARDS_ERR_CRC:
      return "checksum mismatch";
    case ARDS_ERR_SPACE:
      return "output buffer too small";
    default:
      return "unknown status";
  }
}

static int function_known(uint8_t function) {
  return function == ARDS_FN_SAMPLE || function == ARDS_FN_ACK || function == ARDS_FN_COMMAND ||
         function == ARDS_FN_HEARTBEAT;
}

uint16_t ards_can_id(uint8_t function, uint8_t node_id) {
  if (!function_known(function) || node_id > ARDS_NODE_ID_MAX) return 0xFFFFu;
  /* Only commands may be addressed to node 0 (every node). */
  if (node_id == 0 && function != ARDS_FN_COMMAND) return 0xFFFFu;
  return (uint16_t)((function << 7) | node_id);
}

static int begin_frame(uint8_t function, uint8_t node_id, const void* in, ards_can_frame_t* out) {
  uint16_t id;
  if (in == NULL || out == NULL) return ARDS_ERR_NULL;
  id = ards_can_id(function, node_id);
  if (id == 0xFFFFu) return ARDS_ERR_ID;
  memset(out, 0, sizeof(*out));
  out->id = id;
  out->dlc = ARDS_CAN_DLC;
  return ARDS_OK;
}

static int command_known(uint8_t c) { return c >= ARDS_CMD_PING && c <= ARDS_CMD_TARE; }

int ards_encode_sample(uint8_t node_id, const ards_sample_t* in, ards_can_frame_t* out) {
  int rc = begin_frame(ARDS_FN_SAMPLE, node_id, in, out);
  if (rc != ARDS_OK) return rc;
  if (in->t_us > 0xFFFFFFu || (in->flags & ~ARDS_SAMPLE_FLAGS_MASK) != 0) return ARDS_ERR_RANGE;
  put_u16(&out->data[0], in->seq);
  out->data[2] = (uint8_t)(in->t_us & 0xFFu);
  out->data[3] = (uint8_t)((in->t_us >> 8) & 0xFFu);
  out->data[4] = (uint8_t)((in->t_us >> 16) & 0xFFu);
  put_u16(&out->data[5], from_i16(in->raw));
  out->data[7] = in->flags;
  return ARDS_OK;
}

int ards_encode_heartbeat(uint8_t node_id, const ards_heartbeat_t* in, ards_can_frame_t* out) {
  int rc = begin_frame(ARDS_FN_HEARTBEAT, node_id, in, out);
  if (rc != ARDS_OK) return rc;
  if (in->state > ARDS_STATE_FAULT || (in->flags & ~ARDS_HB_FLAGS_MASK) != 0) return ARDS_ERR_RANGE;
  out->data[0] = in->proto_version;
  out->data[1] = in->fw_version;
  out->data[2] = (uint8_t)(in->state | in->flags);
  out->data[3] = in->error_count;
  put_u16(&out->data[4], in->rate_hz);
  put_u16(&out->data[6], in->uptime_s);
  return ARDS_OK;
}

int ards_encode_command(uint8_t node_id, const ards_command_t* in, ards_can_frame_t* out) {
  int rc = begin_frame(ARDS_FN_COMMAND, node_id, in, out);
  if (rc != ARDS_OK) return rc;
  if (!command_known(in->command)) return ARDS_ERR_RANGE;
  out->data[0] = in->command;
  out->data[1] = in->token;
  out->data[2] = in->proto_version;
  out->data[3] = 0;
  put_u32(&out->data[4], in->arg);
  return ARDS_OK;
}

int ards_encode_ack(uint8_t node_id, const ards_ack_t* in, ards_can_frame_t* out) {
  int rc = begin_frame(ARDS_FN_ACK, node_id, in, out);
  if (rc != ARDS_OK) return rc;
  if (in->command == 0 || in->result > ARDS_RESULT_BAD_STATE) return ARDS_ERR_RANGE;
  /* An unknown command code may only be echoed with result UNKNOWN_COMMAND. */
  if (!command_known(in->command) && in->result != ARDS_RESULT_UNKNOWN_COMMAND) return ARDS_ERR_RANGE;
  out->data[0] = in->command;
  out->data[1] = in->token;
  out->data[2] = in->result;
  out->data[3] = in->proto_version;
  put_u32(&out->data[4], from_i32(in->value));
  return ARDS_OK;
}

int ards_decode(const ards_can_frame_t* in, ards_message_t* out) {
  const uint8_t* d;
  uint8_t function;
  uint8_t node_id;
  if (in == NULL || out == NULL) return ARDS_ERR_NULL;
  if (in->id > 0x7FFu) return ARDS_ERR_ID;
  function = (uint8_t)(in->id >> 7);
  node_id = (uint8_t)(in->id & 0x7Fu);
  if (ards_can_id(function, node_id) != in->id) return ARDS_ERR_ID;
  if (in->dlc != ARDS_CAN_DLC) return ARDS_ERR_DLC;
  d = in->data;
  memset(out, 0, sizeof(*out));
  out->function = function;
  out->node_id = node_id;
  switch (function) {
    case ARDS_FN_SAMPLE:
      if ((d[7] & ~ARDS_SAMPLE_FLAGS_MASK) != 0) return ARDS_ERR_RESERVED;
      out->u.sample.seq = get_u16(&d[0]);
      out->u.sample.t_us = (uint32_t)d[2] | ((uint32_t)d[3] << 8) | ((uint32_t)d[4] << 16);
      out->u.sample.raw = as_i16(get_u16(&d[5]));
      out->u.sample.flags = d[7];
      return ARDS_OK;
    case ARDS_FN_HEARTBEAT:
      if ((d[2] & 0xE0u) != 0) return ARDS_ERR_RESERVED;
      if ((d[2] & 0x03u) > ARDS_STATE_FAULT) return ARDS_ERR_RANGE;
      out->u.heartbeat.proto_version = d[0];
      out->u.heartbeat.fw_version = d[1];
      out->u.heartbeat.state = (uint8_t)(d[2] & 0x03u);
      out->u.heartbeat.flags = (uint8_t)(d[2] & ARDS_HB_FLAGS_MASK);
      out->u.heartbeat.error_count = d[3];
      out->u.heartbeat.rate_hz = get_u16(&d[4]);
      out->u.heartbeat.uptime_s = get_u16(&d[6]);
      return ARDS_OK;
    case ARDS_FN_COMMAND:
      if (d[3] != 0) return ARDS_ERR_RESERVED;
      if (!command_known(d[0])) return ARDS_ERR_RANGE;
      out->u.command.command = d[0];
      out->u.command.token = d[1];
      out->u.command.proto_version = d[2];
      out->u.command.arg = get_u32(&d[4]);
      return ARDS_OK;
    default: /* ARDS_FN_ACK: ards_can_id() accepted only known functions */
      if (d[0] == 0 || d[2] > ARDS_RESULT_BAD_STATE) return ARDS_ERR_RANGE;
      if (!command_known(d[0]) && d[2] != ARDS_RESULT_UNKNOWN_COMMAND) return ARDS_ERR_RANGE;
      out->u.ack.command = d[0];
      out->u.ack.token = d[1];
      out->u.ack.result = d[2];
      out->u.ack.proto_version = d[3];
      out->u.ack.value = as_i32(get_u32(&d[4]));
      return ARDS_OK;
  }
}

int ards_encode(const ards_message_t* in, ards_can_frame_t* out) {
  if (in == NULL || out == NULL) return ARDS_ERR_NULL;
  switch (in->function) {
    case ARDS_FN_SAMPLE:
      return ards_encode_sample(in->node_id, &in->u.sample, out);
    case ARDS_FN_HEARTBEAT:
      return ards_encode_heartbeat(in->node_id, &in->u.heartbeat, out);
    case ARDS_FN_COMMAND:
      return ards_encode_command(in->node_id, &in->u.command, out);
    case ARDS_FN_ACK:
      return ards_encode_ack(in->node_id, &in->u.ack, out);
    default:
      return ARDS_ERR_ID;
  }
}

/* ---- UART ---- */

uint16_t ards_crc16(const uint8_t* data, size_t len) {
  uint16_t crc = 0xFFFFu;
  size_t i;
  int bit;
  for (i = 0; i < len; ++i) {
    crc ^= (uint16_t)(data[i] << 8);
    for (bit = 0; bit < 8; ++bit) {
      crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
  }
  return crc;
}

int ards_uart_encode(const ards_can_frame_t* in, uint8_t* out, size_t out_size) {
  uint8_t body[ARDS_UART_BODY_MAX];
  size_t n;
  size_t i;
  size_t code_pos = 0;
  size_t w = 1;
  uint8_t code = 1;
  uint16_t crc;
  if (in == NULL || out == NULL) return ARDS_ERR_NULL;
  if (in->id > 0x7FFu) return ARDS_ERR_ID;
  if (in->dlc > 8u) return ARDS_ERR_DLC;
  put_u16(body, in->id);
  body[2] = in->dlc;
  memcpy(&body[3], in->data, in->dlc);
  crc = ards_crc16(body, 3u + in->dlc);
  put_u16(&body[3u + in->dlc], crc);
  n = 5u + in->dlc;
  /* COBS: the body is shorter than 254 bytes, so there is exactly one overhead byte. */
  if (out_size < n + 2u) return ARDS_ERR_SPACE;
  for (i = 0; i < n; ++i) {
    if (body[i] == 0) {
      out[code_pos] = code;
      code_pos = w++;
      code = 1;
    } else {
      out[w++] = body[i];
      ++code;
    }
  }
  out[code_pos] = code;
  out[w++] = 0x00;
  return (int)w;
}

int ards_uart_decode_packet(const uint8_t* packet, size_t len, ards_can_frame_t* out) {
  uint8_t body[ARDS_UART_BODY_MAX];
  size_t r = 0;
  size_t n = 0;
  uint16_t crc;
  if (out == NULL) return ARDS_ERR_NULL;
  if (len == 0 || len > ARDS_UART_PACKET_MAX - 1u) return ARDS_ERR_LENGTH;
  if (packet == NULL) return ARDS_ERR_NULL;
  while (r < len) {
    uint8_t code = packet[r++];
    uint8_t k;
    if (code == 0) return ARDS_ERR_COBS;
    if (r + (size_t)(code - 1u) > len) return ARDS_ERR_COBS;
    for (k = 1; k < code; ++k) {
      if (packet[r] == 0) return ARDS_ERR_COBS;
      if (n >= sizeof(body)) return ARDS_ERR_LENGTH;
      body[n++] = packet[r++];
    }
    /* A code below 0xFF stands for a zero, except at the very end of the packet. */
    if (code < 0xFFu && r < len) {
      if (n >= sizeof(body)) return ARDS_ERR_LENGTH;
      body[n++] = 0;
    }
  }
  if (n < 5u) return ARDS_ERR_LENGTH;
  if (body[2] > 8u) return ARDS_ERR_DLC;
  if (n != 5u + body[2]) return ARDS_ERR_LENGTH;
  crc = ards_crc16(body, 3u + body[2]);
  if (get_u16(&body[3u + body[2]]) != crc) return ARDS_ERR_CRC;
  if (get_u16(body) > 0x7FFu) return ARDS_ERR_ID;
  memset(out, 0, sizeof(*out));
  out->id = get_u16(body);
  out->dlc = body[2];
  memcpy(out->data, &body[3], body[2]);
  return ARDS_OK;
}

void ards_uart_rx_init(ards_uart_rx_t* rx) {
  if (rx != NULL) memset(rx, 0, sizeof(*rx));
}

int ards_uart_rx_feed(ards_uart_rx_t* rx, uint8_t byte, ards_can_frame_t* out) {
  int rc;
  if (rx == NULL || out == NULL) return ARDS_ERR_NULL;
  if (byte != 0x00) {
    if (rx->len < sizeof(rx->buf)) {
      rx->buf[rx->len++] = byte;
    } else {
      rx->overflow = 1;
    }
    return 0;
  }
  if (rx->len == 0 && !rx->overflow) return 0; /* idle delimiters are allowed */
  rc = rx->overflow ? ARDS_ERR_LENGTH : ards_uart_decode_packet(rx->buf, rx->len, out);
  rx->len = 0;
  rx->overflow = 0;
  return rc == ARDS_OK ? 1 : rc;
}

/* ARDS sensor-node protocol, version 1: encode and decode every frame (see PROTOCOL.md).
 *
 * Portable C99: no heap, no global state; every function works on caller-owned structs, so any
 * number of encoders, decoders and nodes coexist. Decoders validate everything and return a
 * negative ards_status_t on malformed input; they never read outside the given buffers. */
#ifndef ARDS_FW_PROTO_H
#define ARDS_FW_PROTO_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ARDS_PROTO_VERSION 1u
#define ARDS_CAN_DLC 8u
#define ARDS_NODE_ID_MAX 127u
#define ARDS_RATE_MIN_HZ 1u
#define ARDS_RATE_MAX_HZ 1000u

/* Function codes: identifier = function << 7 | node_id. */
enum { ARDS_FN_SAMPLE = 0x3, ARDS_FN_ACK = 0xB, ARDS_FN_COMMAND = 0xC, ARDS_FN_HEARTBEAT = 0xE };

enum { ARDS_SAMPLE_SATURATED = 0x01, ARDS_SAMPLE_GAP_BEFORE = 0x02, ARDS_SAMPLE_FIRST = 0x04 };
#define ARDS_SAMPLE_FLAGS_MASK 0x07u

enum { ARDS_STATE_IDLE = 0, ARDS_STATE_RUNNING = 1, ARDS_STATE_FAULT = 2 };
/* Heartbeat flags, already shifted to their place in byte 2 (state is bits 0-1). */
enum { ARDS_HB_BOOTED = 0x04, ARDS_HB_ADC_FAULT = 0x08, ARDS_HB_TARE_SET = 0x10 };
#define ARDS_HB_FLAGS_MASK 0x1Cu

enum { ARDS_CMD_PING = 1, ARDS_CMD_START = 2, ARDS_CMD_STOP = 3, ARDS_CMD_SET_RATE = 4, ARDS_CMD_TARE = 5 };

enum {
  ARDS_RESULT_OK = 0,
  ARDS_RESULT_BAD_VERSION = 1,
  ARDS_RESULT_BAD_ARG = 2,
  ARDS_RESULT_UNKNOWN_COMMAND = 3,
  ARDS_RESULT_BAD_STATE = 4
};

typedef enum {
  ARDS_OK = 0,
  ARDS_ERR_NULL = -1,     /* a required pointer was NULL */
  ARDS_ERR_DLC = -2,      /* wrong data length */
  ARDS_ERR_ID = -3,       /* identifier out of range, or not this frame's function */
  ARDS_ERR_RESERVED = -4, /* a reserved bit or byte is not zero */
  ARDS_ERR_RANGE = -5,    /* a field value outside its defined set (state, command, result) */
  ARDS_ERR_COBS = -6,     /* UART: broken COBS coding */
  ARDS_ERR_LENGTH = -7,   /* UART: body length does not match its dlc, or too long */
  ARDS_ERR_CRC = -8,      /* UART: checksum mismatch */
  ARDS_ERR_SPACE = -9     /* output buffer too small */
} ards_status_t;

typedef struct {
  uint16_t id; /* 11-bit standard identifier */
  uint8_t dlc;
  uint8_t data[8];
} ards_can_frame_t;

typedef struct {
  uint16_t seq;
  uint32_t t_us; /* low 24 bits of the node clock */
  int16_t raw;
  uint8_t flags; /* ARDS_SAMPLE_* */
} ards_sample_t;

typedef struct {
  uint8_t proto_version;
  uint8_t fw_version; /* major << 4 | minor */
  uint8_t state;      /* ARDS_STATE_* */
  uint8_t flags;      /* ARDS_HB_* */
  uint8_t error_count;
  uint16_t rate_hz;
  uint16_t uptime_s;
} ards_heartbeat_t;

typedef struct {
  uint8_t command; /* ARDS_CMD_* */
  uint8_t token;
  uint8_t proto_version;
  uint32_t arg;
} ards_command_t;

typedef struct {
  uint8_t command;
  uint8_t token;
  uint8_t result; /* ARDS_RESULT_* */
  uint8_t proto_version;
  int32_t value;
} ards_ack_t;

/* Any frame of the protocol, as decoded by ards_decode(). */
typedef struct {
  uint8_t function; /* ARDS_FN_* */
  uint8_t node_id;
  union {
    ards_sample_t sample;
    ards_heartbeat_t heartbeat;
    ards_command_t command;
    ards_ack_t ack;
  } u;
} ards_message_t;

const char* ards_status_name(int status);

/* Identifier helpers. ards_can_id returns 0xFFFF for an invalid function or node. */
uint16_t ards_can_id(uint8_t function, uint8_t node_id);

int ards_encode_sample(uint8_t node_id, const ards_sample_t* in, ards_can_frame_t* out);
int ards_encode_heartbeat(uint8_t node_id, const ards_heartbeat_t* in, ards_can_frame_t* out);
int ards_encode_command(uint8_t node_id, const ards_command_t* in, ards_can_frame_t* out);
int ards_encode_ack(uint8_t node_id, const ards_ack_t* in, ards_can_frame_t* out);

/* Decode one frame of any function; ARDS_OK or a negative ards_status_t. */
int ards_decode(const ards_can_frame_t* in, ards_message_t* out);
/* Encode any message (the inverse of ards_decode). */
int ards_encode(const ards_message_t* in, ards_can_frame_t* out);

/* ---- UART transport: COBS(id, dlc, data, crc16) followed by 0x00. ---- */
#define ARDS_UART_BODY_MAX 13u   /* 2 id + 1 dlc + 8 data + 2 crc */
#define ARDS_UART_PACKET_MAX 15u /* COBS adds one byte per 254, plus the 0x00 delimiter */

uint16_t ards_crc16(const uint8_t* data, size_t len);

/* Writes the packet (delimiter included) to out; returns its length or a negative status. */
int ards_uart_encode(const ards_can_frame_t* in, uint8_t* out, size_t out_size);
/* Decodes one packet given without its 0x00 delimiter. */
int ards_uart_decode_packet(const uint8_t* packet, size_t len, ards_can_frame_t* out);

/* Stream receiver: feed bytes one by one. */
typedef struct {
  uint8_t buf[ARDS_UART_PACKET_MAX];
  uint8_t len;
  uint8_t overflow;
} ards_uart_rx_t;

void ards_uart_rx_init(ards_uart_rx_t* rx);
/* Returns 1 when a frame was completed into *out, 0 when more bytes are needed, and a negative
 * status when a packet ended malformed (it is dropped; the receiver is ready for the next one). */
int ards_uart_rx_feed(ards_uart_rx_t* rx, uint8_t byte, ards_can_frame_t* out);

#ifdef __cplusplus
}
#endif

#endif /* ARDS_FW_PROTO_H */

/* libFuzzer target for the protocol decoders (built with clang -fsanitize=fuzzer,address,undefined).
 *
 * Input layout: byte 0-1 identifier, byte 2 dlc, then data; the whole input is also fed to the
 * UART stream receiver and to the packet decoder. Invariants checked beyond "no crash, no
 * out-of-bounds access": whatever decodes re-encodes to the same bytes. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "ards_fw/proto.h"

static void check_frame_round_trip(const ards_can_frame_t* f) {
  ards_message_t m;
  ards_can_frame_t back;
  if (ards_decode(f, &m) != ARDS_OK) return;
  if (ards_encode(&m, &back) != ARDS_OK) abort();
  if (back.id != f->id || back.dlc != f->dlc || memcmp(back.data, f->data, 8) != 0) abort();
}

static void check_uart_round_trip(const ards_can_frame_t* f) {
  uint8_t packet[ARDS_UART_PACKET_MAX];
  ards_can_frame_t back;
  int n = ards_uart_encode(f, packet, sizeof(packet));
  if (n < 2) abort();
  if (ards_uart_decode_packet(packet, (size_t)(n - 1), &back) != ARDS_OK) abort();
  if (back.id != f->id || back.dlc != f->dlc || memcmp(back.data, f->data, f->dlc) != 0) abort();
}

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  ards_can_frame_t f;
  ards_uart_rx_t rx;
  size_t i;
  memset(&f, 0, sizeof(f));
  if (size >= 3) {
    f.id = (uint16_t)(data[0] | (data[1] << 8));
    f.dlc = data[2];
    memcpy(f.data, data + 3, size - 3 < 8 ? size - 3 : 8);
    check_frame_round_trip(&f);
  }
  if (ards_uart_decode_packet(data, size, &f) == ARDS_OK) check_uart_round_trip(&f);
  ards_uart_rx_init(&rx);
  for (i = 0; i < size; ++i) {
    ards_can_frame_t out;
    if (ards_uart_rx_feed(&rx, data[i], &out) == 1) {
      check_frame_round_trip(&out);
      check_uart_round_trip(&out);
    }
  }
  return 0;
}

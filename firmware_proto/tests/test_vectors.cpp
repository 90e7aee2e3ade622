// The C library reproduces every shared test vector byte for byte (vectors/frames.txt); the
// Python twin checks the same file in tests/test_proto.py.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

extern "C" {
#include "ards_fw/proto.h"
}

namespace {

struct Vector {
  std::string kind;
  std::map<std::string, std::string> kv;
  int line = 0;
};

std::vector<Vector> load_vectors() {
  std::ifstream in(ARDS_VECTORS_FILE);
  std::vector<Vector> out;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream words(line);
    Vector v;
    v.line = n;
    words >> v.kind;
    std::string tok;
    while (words >> tok) {
      const auto eq = tok.find('=');
      if (eq != std::string::npos) v.kv[tok.substr(0, eq)] = tok.substr(eq + 1);
    }
    out.push_back(v);
  }
  return out;
}

long long num(const Vector& v, const std::string& key) {
  const auto it = v.kv.find(key);
  if (it == v.kv.end()) {
    ADD_FAILURE() << "line " << v.line << ": no " << key;
    return 0;
  }
  return std::strtoll(it->second.c_str(), nullptr, 0);
}

std::vector<uint8_t> hex(const std::string& s) {
  std::vector<uint8_t> out;
  if (s == "-") return out;
  for (size_t i = 0; i + 1 < s.size(); i += 2) {
    out.push_back(static_cast<uint8_t>(std::strtoul(s.substr(i, 2).c_str(), nullptr, 16)));
  }
  return out;
}

int error_code(const std::string& name) {
  static const std::map<std::string, int> codes = {
      {"NULL", ARDS_ERR_NULL},         {"DLC", ARDS_ERR_DLC},     {"ID", ARDS_ERR_ID},
      {"RESERVED", ARDS_ERR_RESERVED}, {"RANGE", ARDS_ERR_RANGE}, {"COBS", ARDS_ERR_COBS},
      {"LENGTH", ARDS_ERR_LENGTH},     {"CRC", ARDS_ERR_CRC},     {"SPACE", ARDS_ERR_SPACE}};
  const auto it = codes.find(name);
  return it == codes.end() ? 1 : it->second;
}

ards_message_t fields_of(const Vector& v) {
  ards_message_t m{};
  m.node_id = static_cast<uint8_t>(num(v, "node_id"));
  if (v.kind == "sample") {
    m.function = ARDS_FN_SAMPLE;
    m.u.sample.seq = static_cast<uint16_t>(num(v, "seq"));
    m.u.sample.t_us = static_cast<uint32_t>(num(v, "t_us"));
    m.u.sample.raw = static_cast<int16_t>(num(v, "raw"));
    m.u.sample.flags = static_cast<uint8_t>(num(v, "flags"));
  } else if (v.kind == "heartbeat") {
    m.function = ARDS_FN_HEARTBEAT;
    m.u.heartbeat.proto_version = static_cast<uint8_t>(num(v, "proto_version"));
    m.u.heartbeat.fw_version = static_cast<uint8_t>(num(v, "fw_version"));
    m.u.heartbeat.state = static_cast<uint8_t>(num(v, "state"));
    m.u.heartbeat.flags = static_cast<uint8_t>(num(v, "flags"));
    m.u.heartbeat.error_count = static_cast<uint8_t>(num(v, "error_count"));
    m.u.heartbeat.rate_hz = static_cast<uint16_t>(num(v, "rate_hz"));
    m.u.heartbeat.uptime_s = static_cast<uint16_t>(num(v, "uptime_s"));
  } else if (v.kind == "command") {
    m.function = ARDS_FN_COMMAND;
    m.u.command.command = static_cast<uint8_t>(num(v, "command"));
    m.u.command.token = static_cast<uint8_t>(num(v, "token"));
    m.u.command.proto_version = static_cast<uint8_t>(num(v, "proto_version"));
    m.u.command.arg = static_cast<uint32_t>(num(v, "arg"));
  } else {
    m.function = ARDS_FN_ACK;
    m.u.ack.command = static_cast<uint8_t>(num(v, "command"));
    m.u.ack.token = static_cast<uint8_t>(num(v, "token"));
    m.u.ack.result = static_cast<uint8_t>(num(v, "result"));
    m.u.ack.proto_version = static_cast<uint8_t>(num(v, "proto_version"));
    m.u.ack.value = static_cast<int32_t>(num(v, "value"));
  }
  return m;
}

bool is_valid_kind(const std::string& k) {
  return k == "sample" || k == "heartbeat" || k == "command" || k == "ack";
}

}  // namespace

TEST(Vectors, FileHasEveryKind) {
  std::map<std::string, int> count;
  for (const auto& v : load_vectors()) ++count[v.kind];
  for (const char* k : {"sample", "heartbeat", "command", "ack", "bad_frame", "bad_uart"}) {
    EXPECT_GE(count[k], 3) << k;
  }
}

TEST(Vectors, EncodeGivesTheVectorBytes) {
  for (const auto& v : load_vectors()) {
    if (!is_valid_kind(v.kind)) continue;
    const ards_message_t m = fields_of(v);
    ards_can_frame_t f{};
    ASSERT_EQ(ards_encode(&m, &f), ARDS_OK) << "line " << v.line;
    EXPECT_EQ(f.id, num(v, "id")) << "line " << v.line;
    const auto data = hex(v.kv.at("data"));
    ASSERT_EQ(f.dlc, data.size()) << "line " << v.line;
    EXPECT_EQ(std::vector<uint8_t>(f.data, f.data + f.dlc), data) << "line " << v.line;
    uint8_t packet[ARDS_UART_PACKET_MAX];
    const int n = ards_uart_encode(&f, packet, sizeof(packet));
    ASSERT_GT(n, 0);
    EXPECT_EQ(std::vector<uint8_t>(packet, packet + n), hex(v.kv.at("uart"))) << "line " << v.line;
  }
}

TEST(Vectors, DecodeGivesTheVectorFields) {
  for (const auto& v : load_vectors()) {
    if (!is_valid_kind(v.kind)) continue;
    ards_can_frame_t f{};
    f.id = static_cast<uint16_t>(num(v, "id"));
    const auto data = hex(v.kv.at("data"));
    f.dlc = static_cast<uint8_t>(data.size());
    std::copy(data.begin(), data.end(), f.data);
    ards_message_t got{};
    ASSERT_EQ(ards_decode(&f, &got), ARDS_OK) << "line " << v.line;
    const ards_message_t want = fields_of(v);
    EXPECT_EQ(got.function, want.function);
    EXPECT_EQ(got.node_id, want.node_id);
    EXPECT_EQ(0, std::memcmp(&got.u, &want.u, sizeof(got.u))) << "line " << v.line;

    // The UART packet decodes to the same frame, through the stream receiver too.
    const auto packet = hex(v.kv.at("uart"));
    ards_uart_rx_t rx;
    ards_uart_rx_init(&rx);
    ards_can_frame_t back{};
    int rc = 0;
    for (uint8_t b : packet) rc = ards_uart_rx_feed(&rx, b, &back);
    ASSERT_EQ(rc, 1) << "line " << v.line;
    EXPECT_EQ(back.id, f.id);
    EXPECT_EQ(back.dlc, f.dlc);
    EXPECT_EQ(0, std::memcmp(back.data, f.data, f.dlc));
  }
}

TEST(Vectors, MalformedFramesFailWithTheVectorError) {
  int checked = 0;
  for (const auto& v : load_vectors()) {
    if (v.kind == "bad_frame") {
      ards_can_frame_t f{};
      f.id = static_cast<uint16_t>(num(v, "id"));
      const auto data = hex(v.kv.at("data"));
      // A DLC above 8 cannot be a CAN frame; keep the first 8 bytes and the claimed length.
      f.dlc = static_cast<uint8_t>(data.size());
      std::copy(data.begin(), data.begin() + std::min<size_t>(data.size(), 8), f.data);
      ards_message_t m{};
      EXPECT_EQ(ards_decode(&f, &m), error_code(v.kv.at("error"))) << "line " << v.line;
      ++checked;
    } else if (v.kind == "bad_uart") {
      const auto packet = hex(v.kv.at("packet"));
      ards_can_frame_t f{};
      EXPECT_EQ(ards_uart_decode_packet(packet.data(), packet.size(), &f), error_code(v.kv.at("error")))
          << "line " << v.line;
      ++checked;
    }
  }
  EXPECT_GE(checked, 10);
}

TEST(Uart, Crc16IsCcittFalse) {
  const uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  EXPECT_EQ(ards_crc16(check, sizeof(check)), 0x29B1);
}

TEST(Uart, ReceiverResynchronisesAfterGarbage) {
  ards_can_frame_t f{};
  f.id = 0x181;
  f.dlc = 8;
  for (int i = 0; i < 8; ++i) f.data[i] = static_cast<uint8_t>(i * 37);
  uint8_t packet[ARDS_UART_PACKET_MAX];
  const int n = ards_uart_encode(&f, packet, sizeof(packet));
  ASSERT_GT(n, 0);
  std::vector<uint8_t> stream = {0x55, 0x13, 0x77};     // joined mid-packet
  for (int i = 0; i < 20; ++i) stream.push_back(0x42);  // and an over-long one
  stream.push_back(0x00);
  stream.insert(stream.end(), packet, packet + n);
  stream.insert(stream.end(), packet, packet + n);
  ards_uart_rx_t rx;
  ards_uart_rx_init(&rx);
  int frames = 0;
  int errors = 0;
  for (uint8_t b : stream) {
    ards_can_frame_t out{};
    const int rc = ards_uart_rx_feed(&rx, b, &out);
    if (rc == 1) {
      ++frames;
      EXPECT_EQ(0, std::memcmp(out.data, f.data, 8));
    } else if (rc < 0) {
      ++errors;
    }
  }
  EXPECT_EQ(frames, 2);
  EXPECT_EQ(errors, 1);
}

TEST(Encode, RefusesOutOfRangeFields) {
  ards_can_frame_t f{};
  ards_sample_t s{};
  s.t_us = 0x1000000;
  EXPECT_EQ(ards_encode_sample(1, &s, &f), ARDS_ERR_RANGE);
  s.t_us = 0;
  EXPECT_EQ(ards_encode_sample(0, &s, &f), ARDS_ERR_ID);
  EXPECT_EQ(ards_encode_sample(128, &s, &f), ARDS_ERR_ID);
  EXPECT_EQ(ards_encode_sample(1, nullptr, &f), ARDS_ERR_NULL);
  ards_command_t c{};
  c.command = 6;
  EXPECT_EQ(ards_encode_command(1, &c, &f), ARDS_ERR_RANGE);
  uint8_t small[4];
  s.seq = 1;
  ASSERT_EQ(ards_encode_sample(1, &s, &f), ARDS_OK);
  EXPECT_EQ(ards_uart_encode(&f, small, sizeof(small)), ARDS_ERR_SPACE);
}

TEST(Decode, RandomFramesNeverCrashAndRoundTrip) {
  // A cheap deterministic sweep with the host compiler; the libFuzzer target goes further.
  uint32_t x = 12345;
  int ok = 0;
  for (int i = 0; i < 200000; ++i) {
    ards_can_frame_t f{};
    x = x * 1664525u + 1013904223u;
    f.id = static_cast<uint16_t>(x >> 20);
    f.dlc = static_cast<uint8_t>((x >> 8) % 10 == 9 ? 7 : 8);
    for (auto& b : f.data) {
      x = x * 1664525u + 1013904223u;
      b = static_cast<uint8_t>(x >> 24);
      if ((x & 3) == 0) b = 0;
    }
    ards_message_t m{};
    if (ards_decode(&f, &m) != ARDS_OK) continue;
    ++ok;
    ards_can_frame_t back{};
    ASSERT_EQ(ards_encode(&m, &back), ARDS_OK);
    ASSERT_EQ(back.id, f.id);
    ASSERT_EQ(0, std::memcmp(back.data, f.data, 8));
  }
  EXPECT_GT(ok, 1000);
}

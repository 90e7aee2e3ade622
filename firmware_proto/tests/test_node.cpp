// The reference node logic behind a fake HAL: timing of the slots, lost slots, faults, commands,
// and two nodes side by side (no shared state).
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

extern "C" {
#include "ards_fw/node.h"
}

namespace {

struct FakeBoard {
  uint32_t micros = 4000000000u;  // close to the 32-bit wrap on purpose
  int16_t raw = 100;
  int fail_reads = 0;
  int reads = 0;
  std::vector<ards_message_t> sent;
  ards_node_t node{};

  static int read_adc(void* user, int16_t* raw, int* saturated) {
    auto* b = static_cast<FakeBoard*>(user);
    ++b->reads;
    if (b->fail_reads > 0) {
      --b->fail_reads;
      return -1;
    }
    *raw = b->raw;
    *saturated = b->raw == INT16_MAX || b->raw == INT16_MIN;
    return 0;
  }
  static int send_frame(void* user, const ards_can_frame_t* f) {
    auto* b = static_cast<FakeBoard*>(user);
    ards_message_t m{};
    EXPECT_EQ(ards_decode(f, &m), ARDS_OK);
    b->sent.push_back(m);
    return 0;
  }
  static uint32_t clock(void* user) { return static_cast<FakeBoard*>(user)->micros; }

  explicit FakeBoard(uint8_t id = 1, uint16_t rate = 128) {
    ards_node_hal_t hal{&read_adc, &send_frame, &clock, this};
    ards_node_init(&node, &hal, id, rate);
  }
  void advance_us(uint32_t us) {
    // Poll every 100 us, like a busy firmware main loop.
    for (uint32_t t = 0; t < us; t += 100) {
      micros += 100;
      ards_node_poll(&node);
    }
  }
  void command(uint8_t cmd, uint32_t arg = 0, uint8_t token = 1, uint8_t version = ARDS_PROTO_VERSION,
               uint8_t to = 1) {
    ards_command_t c{cmd, token, version, arg};
    ards_can_frame_t f{};
    ASSERT_EQ(ards_encode_command(to, &c, &f), ARDS_OK);
    ards_node_receive(&node, &f);
  }
  std::vector<ards_message_t> of(uint8_t fn) const {
    std::vector<ards_message_t> out;
    for (const auto& m : sent)
      if (m.function == fn) out.push_back(m);
    return out;
  }
};

}  // namespace

TEST(Node, BootsIdleWithABootedHeartbeat) {
  FakeBoard b;
  b.advance_us(2500000);
  const auto hb = b.of(ARDS_FN_HEARTBEAT);
  ASSERT_EQ(hb.size(), 3u);  // at boot, at 1 s, at 2 s
  EXPECT_EQ(hb[0].u.heartbeat.flags & ARDS_HB_BOOTED, ARDS_HB_BOOTED);
  EXPECT_EQ(hb[1].u.heartbeat.flags & ARDS_HB_BOOTED, 0);
  EXPECT_EQ(hb[0].u.heartbeat.state, ARDS_STATE_IDLE);
  EXPECT_EQ(hb[0].u.heartbeat.proto_version, ARDS_PROTO_VERSION);
  EXPECT_EQ(hb[2].u.heartbeat.uptime_s, 2);
  EXPECT_TRUE(b.of(ARDS_FN_SAMPLE).empty());
}

TEST(Node, SamplesEverySlotWithoutDriftAcrossTheClockWrap) {
  FakeBoard b;
  b.command(ARDS_CMD_START, 128, 9);
  const auto acks = b.of(ARDS_FN_ACK);
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].u.ack.result, ARDS_RESULT_OK);
  EXPECT_EQ(acks[0].u.ack.token, 9);
  EXPECT_EQ(acks[0].u.ack.value, 128);
  b.advance_us(10000000);  // 10 s: the 32-bit micros wraps on the way
  const auto s = b.of(ARDS_FN_SAMPLE);
  ASSERT_EQ(s.size(), 1280u);
  EXPECT_EQ(s.front().u.sample.flags, ARDS_SAMPLE_FIRST);
  for (size_t i = 0; i < s.size(); ++i) {
    EXPECT_EQ(s[i].u.sample.seq, static_cast<uint16_t>(i));
    // Slot k+1 at start + (k+1) * 7812.5 us (floor), so exactly 1e6 us per 128 slots.
    const uint64_t t = (static_cast<uint64_t>(i + 1) * 1000000u) / 128u;
    EXPECT_EQ(s[i].u.sample.t_us, t & 0xFFFFFFu);  // start was at node time 0
    EXPECT_EQ(s[i].u.sample.raw, 100);
  }
  EXPECT_EQ(ards_node_samples_sent(&b.node), 1280u);
}

TEST(Node, LateSlotsAreCountedNotBackfilled) {
  FakeBoard b;
  b.command(ARDS_CMD_START);
  b.advance_us(100000);
  const size_t before = b.of(ARDS_FN_SAMPLE).size();
  b.micros += 50000;  // the main loop stalled for 50 ms: 6 slots pass unserved
  ards_node_poll(&b.node);
  const auto s = b.of(ARDS_FN_SAMPLE);
  ASSERT_EQ(s.size(), before + 1);
  const auto& last = s.back().u.sample;
  EXPECT_EQ(last.flags & ARDS_SAMPLE_GAP_BEFORE, ARDS_SAMPLE_GAP_BEFORE);
  EXPECT_EQ(static_cast<uint16_t>(last.seq - s[before - 1].u.sample.seq), 1u + ards_node_slots_lost(&b.node));
  EXPECT_GE(ards_node_slots_lost(&b.node), 5u);
}

TEST(Node, AdcErrorsLeadToFaultAndBack) {
  FakeBoard b;
  b.command(ARDS_CMD_START);
  b.advance_us(50000);
  b.fail_reads = 5;
  b.advance_us(100000);
  std::vector<uint8_t> states;
  for (const auto& m : b.of(ARDS_FN_HEARTBEAT)) states.push_back(m.u.heartbeat.state);
  // boot (already running), fault after 3 errors, running after the first good read.
  ASSERT_GE(states.size(), 3u);
  EXPECT_EQ(states[states.size() - 2], ARDS_STATE_FAULT);
  EXPECT_EQ(states.back(), ARDS_STATE_RUNNING);
  const auto s = b.of(ARDS_FN_SAMPLE);
  bool gap_seen = false;
  for (size_t i = 1; i < s.size(); ++i) {
    const uint16_t d = static_cast<uint16_t>(s[i].u.sample.seq - s[i - 1].u.sample.seq);
    if (d != 1) {
      EXPECT_EQ(d, 6);  // 5 failed slots consumed their numbers
      EXPECT_TRUE(s[i].u.sample.flags & ARDS_SAMPLE_GAP_BEFORE);
      gap_seen = true;
    }
  }
  EXPECT_TRUE(gap_seen);
}

TEST(Node, CommandsAreAcknowledged) {
  FakeBoard b(3);
  b.command(ARDS_CMD_TARE, 0, 1, ARDS_PROTO_VERSION, 3);  // no readings yet
  b.command(ARDS_CMD_PING, 0, 2, 2, 3);                   // wrong version
  b.command(ARDS_CMD_SET_RATE, 5000, 3, ARDS_PROTO_VERSION, 3);
  b.command(ARDS_CMD_SET_RATE, 250, 4, ARDS_PROTO_VERSION, 3);
  b.command(ARDS_CMD_START, 0, 5, ARDS_PROTO_VERSION, 0);  // broadcast
  b.command(ARDS_CMD_PING, 0, 6, ARDS_PROTO_VERSION, 4);   // another node's: ignored
  b.advance_us(100000);
  b.raw = -7;
  b.advance_us(100000);
  b.command(ARDS_CMD_TARE, 0, 7, ARDS_PROTO_VERSION, 3);
  b.command(ARDS_CMD_STOP, 0, 8, ARDS_PROTO_VERSION, 3);
  // An unknown command code is answered as such.
  ards_can_frame_t f{};
  f.id = 0x603;
  f.dlc = 8;
  f.data[0] = 42;
  f.data[1] = 9;
  f.data[2] = ARDS_PROTO_VERSION;
  ards_node_receive(&b.node, &f);
  const auto acks = b.of(ARDS_FN_ACK);
  ASSERT_EQ(acks.size(), 8u);
  EXPECT_EQ(acks[0].u.ack.result, ARDS_RESULT_BAD_STATE);
  EXPECT_EQ(acks[1].u.ack.result, ARDS_RESULT_BAD_VERSION);
  EXPECT_EQ(acks[2].u.ack.result, ARDS_RESULT_BAD_ARG);
  EXPECT_EQ(acks[3].u.ack.value, 250);
  EXPECT_EQ(acks[4].u.ack.token, 5);
  EXPECT_EQ(acks[5].u.ack.token, 7);
  EXPECT_EQ(acks[5].u.ack.value, -7);  // mean of the last 8 readings
  EXPECT_EQ(acks[6].u.ack.token, 8);
  EXPECT_EQ(acks[7].u.ack.command, 42);
  EXPECT_EQ(acks[7].u.ack.result, ARDS_RESULT_UNKNOWN_COMMAND);
  for (const auto& a : acks) EXPECT_EQ(a.node_id, 3);
  const size_t n = b.of(ARDS_FN_SAMPLE).size();
  EXPECT_NEAR(static_cast<double>(n), 50.0, 1.0);  // 200 ms at 250 Hz
  b.advance_us(100000);
  EXPECT_EQ(b.of(ARDS_FN_SAMPLE).size(), n);  // stopped
}

TEST(Node, TwoNodesDoNotShareState) {
  FakeBoard a(1, 100);
  FakeBoard c(2, 200);
  a.command(ARDS_CMD_START, 0, 1, ARDS_PROTO_VERSION, 1);
  c.command(ARDS_CMD_START, 0, 1, ARDS_PROTO_VERSION, 2);
  for (int i = 0; i < 1000; ++i) {
    a.advance_us(1000);
    c.advance_us(1000);
  }
  EXPECT_EQ(a.of(ARDS_FN_SAMPLE).size(), 100u);
  EXPECT_EQ(c.of(ARDS_FN_SAMPLE).size(), 200u);
  EXPECT_EQ(a.of(ARDS_FN_SAMPLE).front().node_id, 1);
  EXPECT_EQ(c.of(ARDS_FN_SAMPLE).front().node_id, 2);
}

TEST(Node, NextEventIsTheNextSlot) {
  FakeBoard b;
  b.command(ARDS_CMD_START);
  ards_node_poll(&b.node);
  const uint64_t next = ards_node_next_event_us(&b.node);
  EXPECT_EQ(next, 7813u);  // ceil(1e6 / 128)
  b.micros += static_cast<uint32_t>(next - b.node.now_us) - 1;
  ards_node_poll(&b.node);
  EXPECT_TRUE(b.of(ARDS_FN_SAMPLE).empty());
  b.micros += 1;
  ards_node_poll(&b.node);
  EXPECT_EQ(b.of(ARDS_FN_SAMPLE).size(), 1u);
}

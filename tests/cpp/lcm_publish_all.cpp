// Publishes one message of every registered type, each filled with the values that
// tests/test_lcm_roundtrip.py expects, so Python can check the C++ encoding field for field.
// Usage: ards_lcm_publish_all URL SUFFIX [REPEATS] [INTERVAL_MS] [--dump]
// With --dump it also subscribes in-process and prints "CHANNEL HEX" for each message it gets
// back: the way to carry memq:// (an in-process provider) bytes out to Python.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include <lcm/lcm-cpp.hpp>

#include "ards_msgs/arm_command_t.hpp"
#include "ards_msgs/arm_state_t.hpp"
#include "ards_msgs/channels.hpp"
#include "ards_msgs/completion_t.hpp"
#include "ards_msgs/deflection_t.hpp"
#include "ards_msgs/force_sample_t.hpp"
#include "ards_msgs/sampler_command_t.hpp"
#include "ards_msgs/sampler_status_t.hpp"
#include "ards_msgs/supervisor_command_t.hpp"
#include "ards_msgs/trajectory_t.hpp"
#include "ards_msgs/vision_command_t.hpp"
#include "ards_msgs/workflow_state_t.hpp"

namespace m = ards_msgs;

namespace {

template <typename T>
int publish(lcm::LCM& lc, const char* channel, const std::string& suffix, const T& msg) {
  const auto* info = m::find_channel(channel);
  if (info == nullptr || info->type != T::getTypeName()) {
    std::fprintf(stderr, "channel %s is not registered for %s\n", channel, T::getTypeName());
    return 1;
  }
  return lc.publish(std::string(channel) + suffix, &msg) == 0 ? 0 : 1;
}

int publish_all(lcm::LCM& lc, const std::string& sfx) {
  int failures = 0;

  m::force_sample_t force{};
  force.utime = 1000001;
  force.utime_sample = 1000000;
  force.seq = 42;
  force.raw = -12345;
  force.volts = -0.771563;
  force.force_n = 0.375;
  force.status = m::force_sample_t::STATUS_GAP_BEFORE;
  failures += publish(lc, "FORCE", sfx, force);

  m::sampler_status_t status{};
  status.utime = 2000000;
  status.source = "ads1115";
  status.rate_nominal_hz = 128.0;
  status.rate_measured_hz = 131.25;
  status.samples_total = 1280;
  status.drops_total = 2;
  status.errors_total = 3;
  status.tare_n = 0.0125;
  status.state = m::sampler_status_t::STATE_DEGRADED;
  status.message = "2 NACKs in the last second";
  failures += publish(lc, "SAMPLER_STATUS", sfx, status);

  m::sampler_command_t scmd{};
  scmd.utime = 3000000;
  scmd.command = m::sampler_command_t::COMMAND_SET_RATE;
  scmd.arg = 250.0;
  failures += publish(lc, "SAMPLER_COMMAND", sfx, scmd);

  m::arm_command_t acmd{};
  acmd.utime = 4000000;
  acmd.seq = 7;
  acmd.mode = m::arm_command_t::MODE_VELOCITY;
  acmd.target_mm[0] = 1.5;
  acmd.target_mm[1] = -2.25;
  acmd.target_mm[2] = 0.125;
  acmd.velocity_mm_s[0] = 0.0;
  acmd.velocity_mm_s[1] = 0.0;
  acmd.velocity_mm_s[2] = -0.05;
  acmd.max_speed_mm_s = 2.0;
  acmd.spindle_on = true;
  failures += publish(lc, "ARM_COMMAND", sfx, acmd);

  m::arm_state_t astate{};
  astate.utime = 5000000;
  astate.seq_ack = 7;
  astate.tip_mm[0] = 4.0;
  astate.tip_mm[1] = 0.0;
  astate.tip_mm[2] = -0.3;
  astate.tip_velocity_mm_s[0] = 0.5;
  astate.tip_velocity_mm_s[1] = -0.5;
  astate.tip_velocity_mm_s[2] = 0.0;
  astate.mode = m::arm_command_t::MODE_MOVE_TO;
  astate.moving = true;
  astate.spindle_on = false;
  astate.fault = m::arm_state_t::FAULT_WORKSPACE;
  astate.fault_message = "target z below workspace";
  failures += publish(lc, "ARM_STATE", sfx, astate);

  m::deflection_t defl{};
  defl.utime = 6000000;
  defl.utime_frame = 5990000;
  defl.frame_seq = 1234;
  defl.state = m::deflection_t::STATE_DETACHABLE;
  defl.inner_mean_mm = -0.18;
  defl.outer_mean_mm = -0.01;
  defl.d_mean_mm = -0.17;
  defl.threshold_mm = 0.12;
  defl.inner_px = 20000;
  defl.outer_px = 30000;
  defl.valid_fraction = 0.93;
  defl.processing_ms = 6.5;
  failures += publish(lc, "DEFLECTION", sfx, defl);

  m::completion_t comp{};
  comp.utime = 7000000;
  comp.cycle = 12;
  comp.num_points = 32;
  comp.level.resize(32);
  double sum = 0.0;
  for (int i = 0; i < 32; ++i) {
    comp.level[i] = i / 32.0;
    sum += comp.level[i];
  }
  comp.average = sum / 32.0;
  failures += publish(lc, "COMPLETION", sfx, comp);

  m::trajectory_t traj{};
  traj.utime = 8000000;
  traj.cycle = 12;
  traj.num_points = 4;
  traj.x_mm = {4.0, 0.0, -4.0, 0.0};
  traj.y_mm = {0.0, 4.0, 0.0, -4.0};
  traj.z_mm = {-0.1, -0.2, -0.3, -0.4};
  failures += publish(lc, "TRAJECTORY", sfx, traj);

  m::workflow_state_t wf{};
  wf.utime = 9000000;
  wf.phase = m::workflow_state_t::PHASE_PALPATION;
  wf.cycle = 30;
  wf.average_completion = 0.83;
  wf.palpation_round = 2;
  wf.repeat_round = 1;
  wf.num_palpation_points = 4;
  wf.palpation_result = {m::workflow_state_t::RESULT_DETACHABLE, m::workflow_state_t::RESULT_NON_DETACHABLE,
                         m::workflow_state_t::RESULT_PENDING, m::workflow_state_t::RESULT_PENDING};
  wf.force_n = 0.21;
  wf.d_mean_mm = 0.05;
  wf.message = "palpating point 3 of 4";
  failures += publish(lc, "WORKFLOW", sfx, wf);

  m::vision_command_t vcmd{};
  vcmd.utime = 10000000;
  vcmd.command = m::vision_command_t::COMMAND_CAPTURE_BASELINE;
  vcmd.arg = "baseline";
  failures += publish(lc, "VISION_COMMAND", sfx, vcmd);

  m::supervisor_command_t sup{};
  sup.utime = 11000000;
  sup.command = m::supervisor_command_t::COMMAND_ACKNOWLEDGE;
  sup.arg = "checked by operator";
  failures += publish(lc, "SUPERVISOR_COMMAND", sfx, sup);

  return failures;
}

}  // namespace

class Dumper {
 public:
  void on_message(const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
    std::printf("%s ", channel.c_str());
    const auto* bytes = static_cast<const unsigned char*>(rbuf->data);
    for (uint32_t i = 0; i < rbuf->data_size; ++i) std::printf("%02x", bytes[i]);
    std::printf("\n");
  }
};

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s URL SUFFIX [REPEATS] [INTERVAL_MS] [--dump]\n", argv[0]);
    return 2;
  }
  lcm::LCM lc(argv[1]);
  if (!lc.good()) {
    std::fprintf(stderr, "cannot open LCM at %s\n", argv[1]);
    return 1;
  }
  const int repeats = argc > 3 ? std::atoi(argv[3]) : 1;
  const int interval_ms = argc > 4 ? std::atoi(argv[4]) : 50;
  const bool dump = argc > 5 && std::string(argv[5]) == "--dump";
  Dumper dumper;
  if (dump) lc.subscribe(".*", &Dumper::on_message, &dumper);
  for (int i = 0; i < repeats; ++i) {
    if (publish_all(lc, argv[2]) != 0) return 1;
    while (dump && lc.handleTimeout(0) > 0) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(interval_ms));
  }
  return 0;
}

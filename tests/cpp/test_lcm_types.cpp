// The generated C++ types and the channel registry header agree with each other.
#include <gtest/gtest.h>

#include <string_view>
#include <vector>

#include "ards_msgs/channels.hpp"
#include "ards_msgs/completion_t.hpp"
#include "ards_msgs/force_sample_t.hpp"

TEST(ChannelRegistry, NamesAreUniqueAndTyped) {
  for (size_t i = 0; i < ards_msgs::kChannels.size(); ++i) {
    EXPECT_FALSE(ards_msgs::kChannels[i].type.empty());
    for (size_t j = i + 1; j < ards_msgs::kChannels.size(); ++j) {
      EXPECT_NE(ards_msgs::kChannels[i].name, ards_msgs::kChannels[j].name);
    }
  }
  const auto* force = ards_msgs::find_channel("FORCE");
  ASSERT_NE(force, nullptr);
  EXPECT_EQ(force->type, std::string_view(ards_msgs::force_sample_t::getTypeName()));
  EXPECT_DOUBLE_EQ(force->rate_hz, 128.0);
  EXPECT_TRUE(force->authenticated);  // channels.csv's auth column (docs/security.md)
  EXPECT_TRUE(ards_msgs::find_channel("WORKFLOW")->authenticated);
  EXPECT_EQ(ards_msgs::find_channel("NO_SUCH_CHANNEL"), nullptr);
}

TEST(GeneratedTypes, EncodeDecodeRoundTrip) {
  ards_msgs::completion_t c{};
  c.utime = 5;
  c.cycle = 3;
  c.num_points = 3;
  c.level = {0.1, 0.5, 0.9};
  c.average = 0.5;
  std::vector<uint8_t> buf(static_cast<size_t>(c.getEncodedSize()));
  ASSERT_EQ(c.encode(buf.data(), 0, static_cast<int>(buf.size())), static_cast<int>(buf.size()));
  ards_msgs::completion_t d{};
  ASSERT_EQ(d.decode(buf.data(), 0, static_cast<int>(buf.size())), static_cast<int>(buf.size()));
  EXPECT_EQ(d.level, c.level);
  EXPECT_EQ(d.cycle, 3);
  // A truncated buffer is refused, not read past its end.
  ards_msgs::completion_t e{};
  EXPECT_LT(e.decode(buf.data(), 0, static_cast<int>(buf.size()) - 4), 0);
}

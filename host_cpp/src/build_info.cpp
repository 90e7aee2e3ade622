#include "ards/build_info.hpp"

#include <Eigen/Core>
#include <opencv2/core/version.hpp>

namespace ards {

std::map<std::string, std::string> build_info() {
  return {
      {"opencv", CV_VERSION},
      {"eigen", std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) + "." +
                    std::to_string(EIGEN_MINOR_VERSION)},
  };
}

}  // namespace ards

// SPDX-License-Identifier: MIT
// Vector aliases over GLM, used in every layer.
#pragma once
#include <cstdint>
#include <glm/glm.hpp>

namespace nkd {
using Vec3 = glm::vec3;
using DVec3 = glm::dvec3;
using UVec3 = glm::u32vec3;
}  // namespace nkd

#pragma once
// IEEE 754 binary16 ("half") storage for fused features.
//
// GCC 12+ and Clang 15+ have _Float16 in C++ on x86-64 (__FLT16_MAX__ is defined); the Ubuntu
// 20.04 compiler of a ROS Noetic robot (GCC 9) does not. There `Half` is a 16-bit struct whose
// conversions round to nearest, ties to even, exactly like _Float16 and the F16C instructions
// (test/cpp/test_fusion.cpp checks every half value and many floats against _Float16 where the
// compiler has it). Define SEGUE_PORTABLE_HALF to use the struct with any compiler.

#include <cstdint>
#include <cstring>

namespace segue {
namespace half_bits {

//! binary16 bits -> float (exact: every half value is a float).
inline float toFloat(std::uint16_t h) {
  const std::uint32_t sign = static_cast<std::uint32_t>(h & 0x8000u) << 16;
  const std::uint32_t exp = (h >> 10) & 0x1Fu;
  std::uint32_t man = h & 0x3FFu;
  std::uint32_t bits;
  if (exp == 0x1Fu) {
    bits = sign | 0x7F800000u | (man << 13);  // Inf, NaN (payload kept)
  } else if (exp != 0) {
    bits = sign | ((exp + 112u) << 23) | (man << 13);  // normal: rebias 15 -> 127
  } else if (man == 0) {
    bits = sign;  // +-0
  } else {  // subnormal: normalise
    std::uint32_t e = 113u;
    while ((man & 0x400u) == 0) {
      man <<= 1;
      --e;
    }
    bits = sign | (e << 23) | ((man & 0x3FFu) << 13);
  }
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}

//! float -> binary16 bits, round to nearest, ties to even; overflow gives Inf, NaN stays NaN.
inline std::uint16_t fromFloat(float f) {
  std::uint32_t x;
  std::memcpy(&x, &f, sizeof x);
  const std::uint16_t sign = static_cast<std::uint16_t>((x >> 16) & 0x8000u);
  const std::uint32_t exp = (x >> 23) & 0xFFu;
  const std::uint32_t man = x & 0x7FFFFFu;
  if (exp == 0xFFu) {  // Inf, NaN (quiet, top payload bits kept)
    return static_cast<std::uint16_t>(sign | 0x7C00u | (man ? (0x200u | (man >> 13)) : 0u));
  }
  const int e = static_cast<int>(exp) - 127 + 15;
  if (e >= 0x1F) return static_cast<std::uint16_t>(sign | 0x7C00u);  // overflow
  if (e <= 0) {  // subnormal half, or zero
    if (e < -10) return sign;  // below half the smallest subnormal: rounds to 0
    const std::uint32_t m = man | 0x800000u;  // implicit bit
    const int shift = 14 - e;  // 14..24
    std::uint32_t r = m >> shift;
    const std::uint32_t rem = m & ((1u << shift) - 1u), halfway = 1u << (shift - 1);
    if (rem > halfway || (rem == halfway && (r & 1u))) ++r;  // may carry into the normal range
    return static_cast<std::uint16_t>(sign | r);
  }
  std::uint32_t r = (static_cast<std::uint32_t>(e) << 10) | (man >> 13);
  const std::uint32_t rem = man & 0x1FFFu;
  if (rem > 0x1000u || (rem == 0x1000u && (r & 1u))) ++r;  // a carry may round up to Inf
  return static_cast<std::uint16_t>(sign | r);
}

}  // namespace half_bits

#if defined(__FLT16_MAX__) && !defined(SEGUE_PORTABLE_HALF)
using half = _Float16;
#else
//! binary16 storage with _Float16's conversions (explicit both ways, as static_cast needs).
struct Half {
  std::uint16_t bits;
  Half() = default;
  explicit Half(float f) : bits(half_bits::fromFloat(f)) {}
  explicit operator float() const { return half_bits::toFloat(bits); }
};
using half = Half;
#endif
static_assert(sizeof(half) == 2, "half must be 2 bytes");

}  // namespace segue

/* See waveform.h. Integer arithmetic only (the node has no FPU and no libm). */
#include "waveform.h"

int16_t waveform_counts(uint64_t t_us, int* saturated) {
  uint32_t level = (uint32_t)(((t_us / WAVEFORM_STEP_US) * 37u) % 101u); /* hundredths of N */
  uint32_t uv = WAVEFORM_OFFSET_UV + WAVEFORM_UV_PER_CENTI_N * level;
  /* counts = round(uv * 32768 / full scale); the staircase stays far below full scale. */
  uint32_t counts =
      (uint32_t)(((uint64_t)uv * 32768u + WAVEFORM_FULL_SCALE_UV / 2u) / WAVEFORM_FULL_SCALE_UV);
  if (counts > 32767u) counts = 32767u;
  *saturated = counts == 32767u;
  return (int16_t)counts;
}

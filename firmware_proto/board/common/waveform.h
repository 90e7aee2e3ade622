/* The deterministic test input behind the node's read_adc HAL, for boards (or emulators) whose
 * ADC gives no meaningful signal. The same staircase as sim_devices.devices.force_waveform, on the node
 * clock: level k = floor(t / 0.25 s) is ((k * 37) % 101) / 100 N, through a load cell of
 * 0.5 V/N and 0.2 V at 0 N, read as ADS1115-like counts of a 4.096 V full scale. */
#ifndef ARDS_WAVEFORM_H
#define ARDS_WAVEFORM_H

#include <stdint.h>

#define WAVEFORM_STEP_US 250000u
#define WAVEFORM_OFFSET_UV 200000u    /* 0.2 V at 0 N */
#define WAVEFORM_UV_PER_CENTI_N 5000u /* 0.5 V/N */
#define WAVEFORM_FULL_SCALE_UV 4096000u

/* The reading at node time t_us: the counts, and whether they sit at full scale. */
int16_t waveform_counts(uint64_t t_us, int* saturated);

#endif /* ARDS_WAVEFORM_H */

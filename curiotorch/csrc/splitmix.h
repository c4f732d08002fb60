/* Counter-based SplitMix64 streams, the C definition (curiotorch/rng.py holds the Python, numpy and torch
 * ones; tests/test_rng.py checks that all agree).
 *
 * A stream's key is its seed pushed through SplitMix64 once (rng.stream_key, computed in Python); its
 * uniform at counter c is U(c) = (mix(key + c * GOLDEN) >> 11) * 2^-53, in [0, 1), arithmetic mod 2^64.
 */
#ifndef CURIOTORCH_SPLITMIX_H
#define CURIOTORCH_SPLITMIX_H

#include <stdint.h>

static const uint64_t SPLITMIX_GOLDEN = 0x9E3779B97F4A7C15ull;

/* SplitMix64's output function (rng.mix64). */
static inline uint64_t splitmix64_mix(uint64_t z) {
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* U(counter) of the stream with this key (rng.uniform_reference). */
static inline double splitmix64_uniform(uint64_t key, uint64_t counter) {
    return (double)(splitmix64_mix(key + counter * SPLITMIX_GOLDEN) >> 11) * 0x1.0p-53;
}

#endif

/* A single-producer single-consumer byte ring for UART buffers (one side in an interrupt).
 * The capacity is a power of two; head and tail run freely and are masked on access. */
#ifndef ARDS_RING_H
#define ARDS_RING_H

#include <stdint.h>

typedef struct {
  uint8_t* buf;
  uint32_t mask;          /* capacity - 1 */
  volatile uint32_t head; /* written by the producer only */
  volatile uint32_t tail; /* written by the consumer only */
} ring_t;

#define RING_INIT(storage) {(storage), sizeof(storage) - 1u, 0u, 0u}

static inline uint32_t ring_used(const ring_t* r) { return r->head - r->tail; }
static inline uint32_t ring_free(const ring_t* r) { return r->mask + 1u - ring_used(r); }

static inline void ring_put(ring_t* r, uint8_t b) {
  r->buf[r->head & r->mask] = b;
  r->head = r->head + 1u;
}

static inline uint8_t ring_get(ring_t* r) {
  uint8_t b = r->buf[r->tail & r->mask];
  r->tail = r->tail + 1u;
  return b;
}

#endif /* ARDS_RING_H */

/* Single-producer single-consumer ring between two execution contexts (the tick ISR and the
 * background loop), in the shape of CMSIS-DSP's instance structs: the caller owns the buffer,
 * hc_ring_init() only assigns and clears, and each function is one short step.
 *
 *   head  running count of elements written; only the producer writes it
 *   tail  running count of elements taken; only the consumer writes it
 *   size  capacity in elements, a power of two; element i lives at slot i & (size - 1)
 *   buf   the caller's array of `size` elements (the ring never reads or writes it itself)
 *
 * head - tail (modulo 2^32) is the fill level at any time, from either side.  The producer writes
 * the elements at slots hc_ring_slot(r, r->head + j), then publishes them with hc_ring_push();
 * the consumer reads hc_ring_slot(r, r->tail + j), then frees them with hc_ring_pop().
 *
 * Memory order, on both ends: hc_ring_count() and hc_ring_taken() read the indices, then
 * HC_ACQUIRE() (the consumer reads an element only after it has seen the head that publishes it;
 * the producer overwrites a slot only after it has seen the tail that frees it); hc_ring_push()
 * and hc_ring_pop() do HC_RELEASE() before they write their index (the element writes, or reads,
 * are done before the index says so).  C99 has no stdatomic, so one macro per target:
 *   Cortex-M (__ARM_ARCH_7EM__ / 7M / 6M / 8M)  DMB, a compiler barrier too ("memory" clobber)
 *   other GCC/Clang targets (the host builds)   __atomic_thread_fence: on x86 a compiler barrier,
 *                                               on AArch64 a DMB
 *   anything else                               nothing (port it before relying on two contexts) */
#ifndef HC_RING_H
#define HC_RING_H

#include <stdint.h>

#if defined(__ARM_ARCH_7EM__) || defined(__ARM_ARCH_7M__) || defined(__ARM_ARCH_6M__) \
    || defined(__ARM_ARCH_8M_MAIN__) || defined(__ARM_ARCH_8M_BASE__)
#define HC_ACQUIRE() __asm__ volatile("dmb" ::: "memory")
#define HC_RELEASE() __asm__ volatile("dmb" ::: "memory")
#elif defined(__GNUC__)
#define HC_ACQUIRE() __atomic_thread_fence(__ATOMIC_ACQUIRE)
#define HC_RELEASE() __atomic_thread_fence(__ATOMIC_RELEASE)
#else
#define HC_ACQUIRE() ((void)0)
#define HC_RELEASE() ((void)0)
#endif

typedef struct {
    void *buf;                  /* caller-owned: size elements */
    uint32_t size;              /* power of two */
    volatile uint32_t head;     /* written by the producer only */
    volatile uint32_t tail;     /* written by the consumer only */
} hc_ring_t;

static inline void hc_ring_init(hc_ring_t *r, void *buf, uint32_t size)
{
    r->buf = buf;
    r->size = size;
    r->head = 0u;
    r->tail = 0u;
}

/* elements written and not yet taken; the element accesses that follow are ordered after it */
static inline uint32_t hc_ring_count(const hc_ring_t *r)
{
    const uint32_t n = r->head - r->tail;
    HC_ACQUIRE();
    return n;
}

/* the consumer's running count (the producer's view of what has been taken, and the consumer's
 * writes to those elements before it); the reads that follow are ordered after it */
static inline uint32_t hc_ring_taken(const hc_ring_t *r)
{
    const uint32_t t = r->tail;
    HC_ACQUIRE();
    return t;
}

/* slot (array index) of the element with running index i */
static inline uint32_t hc_ring_slot(const hc_ring_t *r, uint32_t i)
{
    return i & (r->size - 1u);
}

/* producer: publish n elements written at slots head .. head + n - 1 */
static inline void hc_ring_push(hc_ring_t *r, uint32_t n)
{
    HC_RELEASE();
    r->head = r->head + n;
}

/* consumer: free n elements read at slots tail .. tail + n - 1 */
static inline void hc_ring_pop(hc_ring_t *r, uint32_t n)
{
    HC_RELEASE();
    r->tail = r->tail + n;
}

#endif /* HC_RING_H */

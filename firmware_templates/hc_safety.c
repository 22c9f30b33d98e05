/* Safety supervision of the tick (README.md "Safety supervision"): the fault latch, the ramp to
 * the safe hold and the sensor checks (encoder jump and stuck, soft limits, saturation time-out,
 * link watchdog).  Runs in the tick context only, on hc_safety_t alone: what else a check needs
 * (the measured position, the last command, the error) is passed in, and what the loop has to do
 * about a fault (rebase, or reset everything it remembers for the open-loop hold) comes back as
 * HC_SAFETY_ bits, which the tick applies (hc_ctrl.c).  None of it changes a number of the
 * control path while no fault is present.
 * All state is the caller's; no heap, no recursion, no VLAs. */
#include <string.h>

#include "hc_proto.h"
#include "hc_shared.h"

void hc_safety_init(hc_safety_t *sf)
{
    memset(sf, 0, sizeof *sf);
    sf->state = HC_STATE_TRACKING;
}

uint32_t hc_safety_begin_stop(hc_safety_t *sf, hc_safety_pos_t at)
{
    if (sf->state == HC_STATE_TRACKING) {
        sf->state = HC_STATE_STOPPING;
        sf->r_hold = hc_clampr(at.y_m, HC_SOFT_LIMIT_M);   /* hold where the tool is, then ramp */
        return HC_SAFETY_REBASE;
    }
    return HC_SAFETY_NONE;
}

/* sensor or number fault: from now on the DAC command itself ramps from its last (finite) value
 * to the safe position; the analog loop holds the spool on its LVDT */
static uint32_t begin_open_loop(hc_safety_t *sf, hc_safety_pos_t at)
{
    if (!sf->open_loop) {
        sf->open_loop = 1u;
        sf->state = HC_STATE_STOPPING;
        sf->r_hold = at.v_last;
        sf->sat_ticks = 0u;
        return HC_SAFETY_OPEN_LOOP;
    }
    return HC_SAFETY_NONE;
}

/* the stop ramp: r_hold towards HC_SAFE_POS_M at HC_STOP_STEP_M a tick, then HOLDING */
void hc_safety_ramp_hold(hc_safety_t *sf)
{
    if (sf->state == HC_STATE_STOPPING) {
        if (sf->r_hold > HC_SAFE_POS_M + HC_STOP_STEP_M) {
            sf->r_hold -= HC_STOP_STEP_M;
        } else if (sf->r_hold < HC_SAFE_POS_M - HC_STOP_STEP_M) {
            sf->r_hold += HC_STOP_STEP_M;
        } else {
            sf->r_hold = HC_SAFE_POS_M;
            sf->state = HC_STATE_HOLDING;
        }
    }
}

/* latch a fault (the first one is kept as the cause) and go to the safe hold */
uint32_t hc_safety_raise(hc_safety_t *sf, uint32_t bit, hc_safety_pos_t at)
{
    if (sf->faults == 0u) {
        sf->first_fault = bit;
    }
    sf->faults |= bit;
    if ((bit & HC_FAULTS_OPEN_LOOP) != 0u) {
        return begin_open_loop(sf, at);
    }
    return hc_safety_begin_stop(sf, at);
}

/* clear_fault: only this clears latched bits; it never resumes tracking.  With no open-loop
 * fault left the hold closes the loop again, bumpless (the offset continues v_3m's slope). */
uint32_t hc_safety_clear(hc_safety_t *sf, uint32_t mask, hc_safety_pos_t at)
{
    sf->faults &= ~mask;
    if (sf->faults == 0u) {
        sf->first_fault = 0u;
    }
    if (sf->open_loop && (sf->faults & HC_FAULTS_OPEN_LOOP) == 0u) {
        sf->open_loop = 0u;
        sf->state = HC_STATE_STOPPING;
        sf->r_hold = hc_clampr(at.y_m, HC_SOFT_LIMIT_M);
        return HC_SAFETY_REBASE;
    }
    return HC_SAFETY_NONE;
}

uint32_t hc_safety_encoder_step(hc_safety_t *sf, uint32_t step, hc_safety_pos_t at)
{
    uint32_t act = HC_SAFETY_NONE;
    if (step > (uint32_t)HC_MAX_ENC_STEP_COUNTS) {
        act = hc_safety_raise(sf, HC_FAULT_ENCODER_JUMP, at);   /* no real motion moves that far in a tick */
    }
    if (step != 0u) {
        sf->enc_same = 0u;
    } else if (sf->enc_same < 0xFFFFFFFFu) {
        sf->enc_same++;
    }
    return act;
}

uint32_t hc_safety_check_sensors(hc_safety_t *sf, uint32_t k, hc_safety_pos_t at)
{
    uint32_t act = HC_SAFETY_NONE;
    if (!sf->open_loop) {
#if HC_STUCK_TICKS > 0
        /* the reading has not changed for HC_STUCK_TICKS while the command moved by more than
         * HC_STUCK_ERROR_M over them (not |v - y|: a load or an LVDT null offset makes that
         * large at standstill; a slow drift of the command is not motion either) */
        if (sf->enc_same >= HC_STUCK_TICKS && k >= HC_STUCK_TICKS
            && hc_absr(at.v_last - sf->vring[k % HC_STUCK_TICKS]) > HC_STUCK_ERROR_M) {
            act |= hc_safety_raise(sf, HC_FAULT_ENCODER_STUCK, at);
        }
#else
        (void)k;
#endif
        if (hc_absr(at.y_m) > HC_SOFT_LIMIT_M) {
            act |= hc_safety_raise(sf, HC_FAULT_SOFT_LIMIT, at);
        }
    }
    return act;
}

void hc_safety_record_command(hc_safety_t *sf, uint32_t k, hc_real_t v)
{
#if HC_STUCK_TICKS > 0
    sf->vring[k % HC_STUCK_TICKS] = v;
#else
    (void)sf;
    (void)k;
    (void)v;
#endif
}

uint32_t hc_safety_check_saturation(hc_safety_t *sf, uint32_t saturated, hc_safety_pos_t at)
{
#if HC_SAT_FAULT_TICKS > 0
    if (saturated) {
        sf->sat_ticks++;
        if (sf->sat_ticks >= HC_SAT_FAULT_TICKS) {
            return hc_safety_raise(sf, HC_FAULT_SATURATION, at);  /* the loop has lost its authority */
        }
    } else {
        sf->sat_ticks = 0u;
    }
#else
    (void)sf;
    (void)saturated;
    (void)at;
#endif
    return HC_SAFETY_NONE;
}

uint32_t hc_safety_check_tracking(hc_safety_t *sf, hc_real_t e, hc_safety_pos_t at)
{
    if (sf->state == HC_STATE_TRACKING && hc_absr(e) > HC_MAX_TRACKING_ERROR_M) {
        return hc_safety_raise(sf, HC_FAULT_TRACKING, at);
    }
    return HC_SAFETY_NONE;
}

void hc_safety_watch_link(hc_safety_t *sf, uint32_t rx_alive)
{
    if (rx_alive != sf->link_seen) {
        sf->link_seen = rx_alive;
        sf->link_silent_ticks = 0u;
    } else if (sf->link_silent_ticks < 0xFFFFFFFFu) {
        sf->link_silent_ticks++;
    }
}

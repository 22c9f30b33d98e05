/*
 * emu_loop.h - the host emulator: generated firmware + rig model + a HAL between them.
 *
 * One shared object holds the generated controller core (hc_ctrl.c, hc_dsp.c, hc_data.c,
 * hc_proto.c), the rig (rig.c) and this file, which implements the firmware's HAL on the rig:
 *   hc_hal_read_encoder  the rig's laser encoder counts after the previous tick
 *   hc_hal_read_master   a master (spindle) encoder turning at a constant whole number of
 *                        counts per tick, so the firmware's cam table is sampled exactly
 *   hc_hal_write_dac     v_3m, held by the rig over the next control period (zero-order hold)
 * One emulator is one hc_emu_t (the firmware instance, the rig and this HAL's state), owned by the
 * caller (hc_emu_size() bytes): any number run side by side in one process, on one copy of the
 * library.  The loops are here, not in Python (one cffi call per run or per real-time chunk).
 */
#ifndef HC_EMU_LOOP_H
#define HC_EMU_LOOP_H

#include <stdint.h>

#include "hc_ctrl.h"
#include "rig.h"

/* why a tracking run stopped early (hc_emu_track's *reason) */
enum { HC_EMU_OK = 0, HC_EMU_DIVERGED = 1, HC_EMU_STOP_HIT = 2, HC_EMU_NONFINITE = 3 };

typedef struct {
    uint64_t ticks;          /* firmware ticks run since hc_emu_init */
    uint32_t master;         /* master counts the firmware reads at its next tick */
    uint32_t master_step;    /* counts per tick (constant master speed) */
    uint32_t master_cpr;     /* counts per master revolution */
    int32_t encoder_counts;  /* laser encoder the firmware reads at its next tick */
    double v3m_m;            /* last command written to the DAC */
    hc_rig_out out;          /* rig outputs after the last period */
} hc_emu_status;

/* the emulator instance: firmware (hc_t), rig and HAL state (its layout is emu_loop.c's) */
typedef struct hc_emu_s hc_emu_t;

/* sizeof(hc_emu_t), for the caller that allocates it */
uint32_t hc_emu_size(void);

/* the instance's firmware, for the link calls of hc_ctrl.h (commands, telemetry, signals) */
hc_t *hc_emu_firmware(hc_emu_t *e);

/* Reset firmware (hc_init) and rig (hc_rig_init with seed); master at angle 0. */
void hc_emu_init(hc_emu_t *e, const hc_rig_params *p, uint64_t seed, uint32_t master_step, uint32_t master_cpr);

/* Closed-loop tracking for up to n ticks, mirroring sim.experiments.closedloop.run_loop: per tick k the
 * firmware reads y[k] (the encoder after tick k-1), computes v_3m[k], then the rig advances one
 * period.  Records r[k], y[k] (firmware signals) and v[k] (any array may be NULL).  Stops after
 * tick k when the new encoder reading is not finite, differs from r_next[k] by more than
 * divergence_m, or the piston reached an end stop; returns the ticks run, *reason one of HC_EMU_. */
int64_t hc_emu_track(hc_emu_t *e, int64_t n, const double *r_next, double divergence_m,
                     double *r_m, double *y_m, double *v_m, int32_t *reason);

/* hc_emu_track with the master's reading given tick by tick: master[k] is what the firmware reads
 * at tick k (any master motion: generator.core.master.MasterProfile.counts); r_next[k] is the
 * reference the divergence rule compares the encoder after tick k with. */
int64_t hc_emu_track_master(hc_emu_t *e, int64_t n, const uint32_t *master, const double *r_next,
                            double divergence_m, double *r_m, double *y_m, double *v_m, int32_t *reason);

/* Cam tracking at the firmware's own cam scale, in chunks of `chunk` ticks: what a host loop of
 * hc_emu_track calls does, without a return to the host per chunk.  Before chunk c the cam scale
 * is read from hc_signals(), r_next[i] = scale * table[(k0 + c chunk + 1 + i) mod n_table]; the
 * chunk's error r - y goes to e_m[c chunk + i], then the signals' cam_scale, controller and faults
 * to scale[c], controller[c], faults[c]; then the background loop runs (hc_background) and the
 * transmit ring is drained and dropped, as the host's reading of the link would.  Stops after a
 * chunk that ended early (*reason as hc_emu_track's) or with a fault latched; returns the chunks
 * completed (a stopped one not counted; its faults[c] is set).  chunk is at most 1024. */
int64_t hc_emu_track_cam(hc_emu_t *e, int64_t n_chunks, int32_t chunk, const double *table, int32_t n_table, int64_t k0,
                         double divergence_m, double *e_m, double *scale, uint32_t *controller,
                         uint32_t *faults, int32_t *reason);

/* Run n ticks with nothing recorded (real-time chunks); returns the total ticks since init. */
uint64_t hc_emu_run(hc_emu_t *e, uint32_t n);

/* Fault injection: supply pressure factor (1 = nominal). */
void hc_emu_set_supply_scale(hc_emu_t *e, double scale);

const hc_emu_status *hc_emu_status_get(const hc_emu_t *e);

/* The emulated rig (its saturation counters and limits, sim/verdicts.py). */
hc_rig *hc_emu_rig(hc_emu_t *e);

#endif /* HC_EMU_LOOP_H */

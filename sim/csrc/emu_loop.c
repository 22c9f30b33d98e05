/*
 * emu_loop.c - HAL of the generated firmware on the rig model, and the emulator loops.
 * See emu_loop.h.  The firmware core is compiled unchanged; only its HAL is this file
 * (in place of the generated hc_hal_sim.c, which takes its inputs from a harness).
 */
#include "emu_loop.h"

#include <math.h>
#include <string.h>

#include "hc_ctrl.h"
#include "hc_hal.h"

static hc_rig rig;
static hc_emu_status st;

int32_t hc_hal_read_encoder(void) { return st.encoder_counts; }
uint32_t hc_hal_read_master(void) { return st.master; }
void hc_hal_write_dac(hc_real_t v3m_m) { st.v3m_m = (double)v3m_m; }

static int32_t clamp_counts(int64_t c)
{
    if (c > INT32_MAX) return INT32_MAX;
    if (c < INT32_MIN) return INT32_MIN;
    return (int32_t)c;
}

void hc_emu_init(const hc_rig_params *p, uint64_t seed, uint32_t master_step, uint32_t master_cpr)
{
    memset(&st, 0, sizeof st);
    hc_rig_init(&rig, p, seed);
    st.master_step = master_step;
    st.master_cpr = master_cpr ? master_cpr : 1u;
    /* the reading before the first period: the rig starts at null */
    st.encoder_counts = clamp_counts((int64_t)floor(rig.x[HC_X_P] / p->encoder_resolution + 0.5));
    hc_init();
}

/* one firmware tick, then one rig period with its command held */
static void tick(void)
{
    hc_step();
    hc_rig_step(&rig, st.v3m_m, &st.out);
    st.encoder_counts = clamp_counts(st.out.encoder_counts);
    st.master = (uint32_t)(((uint64_t)st.master + st.master_step) % st.master_cpr);
    st.ticks++;
}

int64_t hc_emu_track(int64_t n, const double *r_next, double divergence_m,
                     double *r_m, double *y_m, double *v_m, int32_t *reason)
{
    return hc_emu_track_master(n, NULL, r_next, divergence_m, r_m, y_m, v_m, reason);
}

int64_t hc_emu_track_master(int64_t n, const uint32_t *master, const double *r_next, double divergence_m,
                            double *r_m, double *y_m, double *v_m, int32_t *reason)
{
    const hc_signals_t *s = hc_signals();
    int64_t k;
    *reason = HC_EMU_OK;
    for (k = 0; k < n; k++) {
        if (master) {
            st.master = master[k];
        }
        tick();
        if (r_m) r_m[k] = (double)s->r_m;
        if (y_m) y_m[k] = (double)s->y_m;
        if (v_m) v_m[k] = st.v3m_m;
        if (!isfinite(st.out.encoder_m)) {
            *reason = HC_EMU_NONFINITE;
        } else if (fabs(st.out.encoder_m - r_next[k]) > divergence_m) {
            *reason = HC_EMU_DIVERGED;
        }
        if (rig.stop_hits) {
            *reason = HC_EMU_STOP_HIT;
        }
        if (*reason != HC_EMU_OK) {
            return k + 1;
        }
    }
    return n;
}

uint64_t hc_emu_run(uint32_t n)
{
    uint32_t k;
    for (k = 0u; k < n; k++) {
        tick();
    }
    return st.ticks;
}

void hc_emu_set_supply_scale(double scale) { rig.supply_scale = scale; }

const hc_emu_status *hc_emu_status_get(void) { return &st; }

hc_rig *hc_emu_rig(void) { return &rig; }

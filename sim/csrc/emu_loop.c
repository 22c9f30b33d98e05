/*
 * emu_loop.c - HAL of the generated firmware on the rig model, and the emulator loops.
 * See emu_loop.h.  The firmware core is compiled unchanged; this file is its board: it reads
 * the rig's sensors into hc_step() and holds its command over the next rig period, per instance.
 */
#include "emu_loop.h"

#include <math.h>
#include <string.h>

struct hc_emu_s {
    hc_t fw;                 /* the firmware instance */
    hc_rig rig;
    hc_emu_status st;
};

uint32_t hc_emu_size(void) { return (uint32_t)sizeof(hc_emu_t); }

hc_t *hc_emu_firmware(hc_emu_t *e) { return &e->fw; }

static int32_t clamp_counts(int64_t c)
{
    if (c > INT32_MAX) return INT32_MAX;
    if (c < INT32_MIN) return INT32_MIN;
    return (int32_t)c;
}

void hc_emu_init(hc_emu_t *e, const hc_rig_params *p, uint64_t seed, uint32_t master_step, uint32_t master_cpr)
{
    memset(&e->st, 0, sizeof e->st);
    hc_rig_init(&e->rig, p, seed);
    e->st.master_step = master_step;
    e->st.master_cpr = master_cpr ? master_cpr : 1u;
    /* the reading before the first period: the rig starts at null */
    e->st.encoder_counts = clamp_counts((int64_t)floor(e->rig.x[HC_X_P] / p->encoder_resolution + 0.5));
    hc_init(&e->fw);
}

/* one firmware tick (HAL: encoder and master readings in, command out), then one rig period
 * with its command held */
static void tick(hc_emu_t *e)
{
    hc_emu_status *st = &e->st;
    st->v3m_m = (double)hc_step(&e->fw, st->encoder_counts, st->master);
    hc_rig_step(&e->rig, st->v3m_m, &st->out);
    st->encoder_counts = clamp_counts(st->out.encoder_counts);
    st->master = (uint32_t)(((uint64_t)st->master + st->master_step) % st->master_cpr);
    st->ticks++;
}

int64_t hc_emu_track(hc_emu_t *e, int64_t n, const double *r_next, double divergence_m,
                     double *r_m, double *y_m, double *v_m, int32_t *reason)
{
    return hc_emu_track_master(e, n, NULL, r_next, divergence_m, r_m, y_m, v_m, reason);
}

int64_t hc_emu_track_master(hc_emu_t *e, int64_t n, const uint32_t *master, const double *r_next,
                            double divergence_m, double *r_m, double *y_m, double *v_m, int32_t *reason)
{
    const hc_signals_t *s = hc_signals(&e->fw);
    int64_t k;
    *reason = HC_EMU_OK;
    for (k = 0; k < n; k++) {
        if (master) {
            e->st.master = master[k];
        }
        tick(e);
        if (r_m) r_m[k] = (double)s->r_m;
        if (y_m) y_m[k] = (double)s->y_m;
        if (v_m) v_m[k] = e->st.v3m_m;
        if (!isfinite(e->st.out.encoder_m)) {
            *reason = HC_EMU_NONFINITE;
        } else if (fabs(e->st.out.encoder_m - r_next[k]) > divergence_m) {
            *reason = HC_EMU_DIVERGED;
        }
        if (e->rig.stop_hits) {
            *reason = HC_EMU_STOP_HIT;
        }
        if (*reason != HC_EMU_OK) {
            return k + 1;
        }
    }
    return n;
}

int64_t hc_emu_track_cam(hc_emu_t *e, int64_t n_chunks, int32_t chunk, const double *table, int32_t n_table, int64_t k0,
                         double divergence_m, double *e_m, double *scale, uint32_t *controller,
                         uint32_t *faults, int32_t *reason)
{
    enum { MAX_CHUNK = 1024 };
    double r_next[MAX_CHUNK], r[MAX_CHUNK], y[MAX_CHUNK];
    uint8_t drain[1024];
    const hc_signals_t *s = hc_signals(&e->fw);
    int64_t c;
    int32_t i;
    *reason = HC_EMU_OK;
    if (chunk <= 0 || chunk > MAX_CHUNK || n_table <= 0) {
        *reason = HC_EMU_NONFINITE;
        return 0;
    }
    for (c = 0; c < n_chunks; c++) {
        const double sc = (double)s->cam_scale;
        const int64_t base = k0 + c * (int64_t)chunk + 1;
        int64_t done;
        for (i = 0; i < chunk; i++) {
            r_next[i] = sc * table[(base + i) % n_table];
        }
        done = hc_emu_track(e, chunk, r_next, divergence_m, r, y, NULL, reason);
        for (i = 0; i < (int32_t)done; i++) {
            e_m[c * (int64_t)chunk + i] = r[i] - y[i];
        }
        scale[c] = (double)s->cam_scale;
        controller[c] = s->controller;
        faults[c] = s->faults;
        if (done != chunk || s->faults != 0u) {
            return c;
        }
        hc_background(&e->fw);
        while (hc_tx_pop(&e->fw, drain, (uint32_t)sizeof drain) != 0u) {
        }
    }
    return n_chunks;
}

uint64_t hc_emu_run(hc_emu_t *e, uint32_t n)
{
    uint32_t k;
    for (k = 0u; k < n; k++) {
        tick(e);
    }
    return e->st.ticks;
}

void hc_emu_set_supply_scale(hc_emu_t *e, double scale) { e->rig.supply_scale = scale; }

const hc_emu_status *hc_emu_status_get(const hc_emu_t *e) { return &e->st; }

hc_rig *hc_emu_rig(hc_emu_t *e) { return &e->rig; }

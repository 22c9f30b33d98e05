/*
 * rig.c - right-hand side and fixed-step RK4 integrator of the rig model.
 *
 * Model (Merritt, Hydraulic Control Systems, ch. 5-7; paper Sec. II):
 *   analog loop   e = K_p (K_xu v_3m - (K_xu x_LVDT + n_v)),  i_cmd = sat(K_a e)
 *   coil          tau di/dt = i_cmd - i
 *   torque motor  x_f'' = w_a^2 (k_t i - k_fb x_s - x_f) - 2 z_a w_a x_f'
 *   pilot stage   x_s'  = R tanh(k_pilot x_f / R), R = k_pilot x_f_max (rate limit)
 *   main stage    Q = Cd w o(x_s) sqrt(2 dp / rho) per metering edge,
 *                 reduced flow gain in the null region, null leakage
 *   chambers      V_i/beta_e(P_i) dP_i/dt = Q_i -+ A v -+ C_l (P1 - P2), beta_e the
 *                 oil-and-hose modulus in series with the free air's (entrained air,
 *                 polytropic: stiff at the working pressure, soft near tank pressure)
 *   piston        m v' = A (P1 - P2) - B v - F_stribeck(v) + F_stop(x, v)
 *   LVDT          eq. (1) of the paper on x_p, plus electrical noise n_v
 *   encoder       laser encoder, x_p quantised to its resolution
 * Integration, classical RK4 either way: integrator_scheme 2 (the default rig) with the
 *   inputs continuous inside a control period (the analyzer's sine and the pump ripple at each
 *   stage's time, the LVDT noise on scheme 1's 50 us grid) and more sub-steps
 *   where a stiffness bound asks for them; integrator_scheme 1 (rig files written before
 *   scheme 2): integrator_substeps steps per period, noise and set-point held per sub-step.
 */
#include "rig.h"

#include <math.h>
#include <string.h>

/* splitmix64: small, seedable, identical on every platform. */
static uint64_t rng_next(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static double rng_uniform(uint64_t *s)
{
    return ((double)(rng_next(s) >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

static double rng_gauss(uint64_t *s)
{
    double u1 = rng_uniform(s), u2 = rng_uniform(s);
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

static double clamp(double x, double lo, double hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

/* tanh from one exp: (1 - e) / (1 + e), e = exp(-2 |x|), exactly +-1 beyond |x| = 19.5 (where
 * tanh is 1 to double precision); for |x| < 2^-10 the odd Taylor series to x^7 (its error below
 * 2e-22 relative there), so small arguments keep full relative precision.  About half the cost
 * of libm's tanh, deterministic on a given libm. */
static double tanh_sat(double x)
{
    double ax = fabs(x);
    if (ax > 19.5) return x > 0.0 ? 1.0 : -1.0;
    if (ax < 0.0009765625) {
        double x2 = x * x;
        return x * (1.0 - x2 * (1.0 / 3.0 - x2 * (2.0 / 15.0 - x2 * (17.0 / 315.0))));
    }
    double e = exp(-2.0 * ax), t = (1.0 - e) / (1.0 + e);
    return x > 0.0 ? t : -t;
}

/* Turbulent orifice law sqrt(2 dp / rho) sgn(dp), made laminar for
 * |dp| << dp_laminar so that the Jacobian stays finite at dp = 0. */
static double orifice_speed(double dp, double dp_lam, double k_or)
{
    double root = sqrt(sqrt(dp * dp + dp_lam * dp_lam));
    return k_or * dp / root;   /* k_or = sqrt(2 / rho), taken once per call of the valve law */
}

/* Effective bulk modulus of oil with free (entrained) air at absolute pressure pc
 * (Merritt ch. 2; Yu, Chen and Lu 1994): the air's volume per liquid volume is
 * eps = a/(1-a) (p_atm/pc)^(1/n) for a share a at atmospheric pressure, and the mixture's
 * modulus (1 + eps) / (1/beta + eps/(n pc)).  With no air it is beta itself. */
#define HC_P_ATM 101325.0
static double chamber_beta(const hc_rig_params *p, double pc)
{
    double a = p->hydraulics_air_fraction;
    if (a <= 0.0) return p->hydraulics_beta;
    double n = p->hydraulics_air_polytropic, r = HC_P_ATM / pc;
    double eps = a / (1.0 - a) * (n == 1.0 ? r : pow(r, 1.0 / n));
    return (1.0 + eps) / (1.0 / p->hydraulics_beta + eps / (n * pc));
}

typedef struct {
    double v3m;      /* set-point held over the sub-step, m */
    double noise_v;  /* LVDT noise held over the sub-step, V */
    double p_supply; /* supply pressure over the sub-step, Pa */
} hc_inputs;

void hc_rig_valve_flows(const hc_rig_params *p, double xs, double p1, double p2, double ps,
                        double *q1, double *q2)
{
    double xsc = clamp(xs, -p->valve_x_spool_max, p->valve_x_spool_max);
    double xe = xsc;
    if (p->valve_null_width > 0.0)
        xe -= p->valve_null_gain_deficit * p->valve_null_width * tanh_sat(xsc / p->valve_null_width);
    double pos = xe > 0.0 ? xe : 0.0, neg = xe < 0.0 ? -xe : 0.0;
    double cdw = p->valve_c_d * p->valve_w_area;
    double pt = p->hydraulics_p_tank, dpl = p->valve_dp_laminar, rho = sqrt(2.0 / p->hydraulics_rho);
    *q1 = cdw * ((p->valve_x_leak + pos) * orifice_speed(ps - p1, dpl, rho)
               - (p->valve_x_leak + neg) * orifice_speed(p1 - pt, dpl, rho));
    *q2 = cdw * ((p->valve_x_leak + neg) * orifice_speed(ps - p2, dpl, rho)
               - (p->valve_x_leak + pos) * orifice_speed(p2 - pt, dpl, rho));
}

static void rhs(const hc_rig_params *p, const hc_inputs *u, const double *x, double *dx)
{
    /* LVDT, eq. (1), in phase-variable form with unit DC gain */
    dx[HC_X_LVDT0] = x[HC_X_LVDT1];
    dx[HC_X_LVDT1] = x[HC_X_LVDT2];
    dx[HC_X_LVDT2] = p->lvdt_a0 * (x[HC_X_P] - x[HC_X_LVDT0])
                   - p->lvdt_a1 * x[HC_X_LVDT1] - p->lvdt_a2 * x[HC_X_LVDT2];

    /* servo amplifier: analog proportional loop with current limit */
    double e_v = p->amplifier_k_p * (p->amplifier_k_xu * (u->v3m - x[HC_X_LVDT0]) - u->noise_v);
    double i_cmd = clamp(p->amplifier_k_a * e_v, -p->amplifier_i_max, p->amplifier_i_max);
    dx[HC_X_I] = (i_cmd - x[HC_X_I]) / p->amplifier_tau_coil;

    /* torque motor and flapper with mechanical spool feedback */
    double wa = 6.283185307179586 * p->valve_f_armature;
    double xf_cmd = p->valve_k_torque * x[HC_X_I] - p->valve_k_feedback * x[HC_X_S];
    dx[HC_X_F] = x[HC_X_FDOT];
    dx[HC_X_FDOT] = wa * wa * (xf_cmd - x[HC_X_F]) - 2.0 * p->valve_zeta_armature * wa * x[HC_X_FDOT];

    /* pilot stage: spool speed limited by the nozzle flow; stroke limit */
    double xs = x[HC_X_S];
    /* the nozzle flow saturates progressively as the flapper nears a nozzle:
     * spool speed = R tanh(k_pilot x_f / R), R = k_pilot x_flapper_max */
    double vs_max = p->valve_k_pilot * p->valve_x_flapper_max;
    double vs = vs_max * tanh_sat(p->valve_k_pilot * x[HC_X_F] / vs_max);
    if ((xs >= p->valve_x_spool_max && vs > 0.0) || (xs <= -p->valve_x_spool_max && vs < 0.0))
        vs = 0.0;
    dx[HC_X_S] = vs;

    /* main stage metering edges with reduced null flow gain and leakage */
    double p1 = x[HC_X_P1] > p->hydraulics_p_min ? x[HC_X_P1] : p->hydraulics_p_min;
    double p2 = x[HC_X_P2] > p->hydraulics_p_min ? x[HC_X_P2] : p->hydraulics_p_min;
    double q1, q2;
    hc_rig_valve_flows(p, xs, p1, p2, u->p_supply, &q1, &q2);

    /* chambers: volumes change with piston position */
    double a = p->actuator_area, xp = x[HC_X_P], v = x[HC_X_V];
    double v1 = p->hydraulics_v_dead + a * (p->actuator_half_stroke + xp);
    double v2 = p->hydraulics_v_dead + a * (p->actuator_half_stroke - xp);
    double vmin = 0.5 * p->hydraulics_v_dead;
    if (v1 < vmin) v1 = vmin;
    if (v2 < vmin) v2 = vmin;
    double ql = p->hydraulics_c_leak * (p1 - p2);
    double dp1 = chamber_beta(p, p1) / v1 * (q1 - a * v - ql);
    double dp2 = chamber_beta(p, p2) / v2 * (q2 + a * v + ql);
    if (x[HC_X_P1] <= p->hydraulics_p_min && dp1 < 0.0) dp1 = 0.0;
    if (x[HC_X_P2] <= p->hydraulics_p_min && dp2 < 0.0) dp2 = 0.0;
    dx[HC_X_P1] = dp1;
    dx[HC_X_P2] = dp2;

    /* piston: viscous + Coulomb/Stribeck friction (smoothed sign), end stops */
    double vr = v / p->actuator_v_stribeck;
    /* exp(-40) = 4e-18: beyond, the Stribeck term is below the Coulomb term's last bit */
    double stribeck = vr * vr < 40.0 ? exp(-vr * vr) : 0.0;
    double f_fric = (p->actuator_f_coulomb + (p->actuator_f_static - p->actuator_f_coulomb) * stribeck)
                  * tanh_sat(v / p->actuator_v_smooth) + p->actuator_b_viscous * v;
    double f_stop = 0.0, hs = p->actuator_half_stroke;
    if (xp > hs) f_stop = -p->actuator_k_stop * (xp - hs) - (v > 0.0 ? p->actuator_c_stop * v : 0.0);
    if (xp < -hs) f_stop = -p->actuator_k_stop * (xp + hs) - (v < 0.0 ? p->actuator_c_stop * v : 0.0);
    dx[HC_X_P] = v;
    dx[HC_X_V] = (a * (p1 - p2) - f_fric + f_stop) / p->actuator_mass;
}

int hc_rig_check(const hc_rig_params *p)
{
    const double *f = (const double *)p;
    size_t n = sizeof(*p) / sizeof(double);
    for (size_t k = 0; k < n; k++)
        if (!isfinite(f[k])) return -(int)k - 1;
    if (p->integrator_dt <= 0.0 || p->integrator_substeps < 1.0
        || p->integrator_substeps > HC_MAX_SUBSTEPS || (p->integrator_scheme != 1.0 && p->integrator_scheme != 2.0)) return -1000;
    if (p->actuator_mass <= 0.0 || p->actuator_area <= 0.0 || p->hydraulics_beta <= 0.0) return -1001;
    if (p->hydraulics_air_fraction < 0.0 || p->hydraulics_air_fraction >= 1.0
        || p->hydraulics_air_polytropic < 1.0) return -1004;
    if (p->amplifier_tau_coil <= 0.0 || p->valve_f_armature <= 0.0) return -1002;
    if (p->actuator_v_stribeck <= 0.0 || p->actuator_v_smooth <= 0.0) return -1003;
    return 0;
}

void hc_rig_init(hc_rig *r, const hc_rig_params *p, uint64_t seed)
{
    memset(r, 0, sizeof(*r));
    r->p = *p;
    r->rng = seed ^ 0x6A09E667F3BCC909ULL;
    r->ripple_phase = 6.283185307179586 * rng_uniform(&r->rng);
    r->supply_scale = 1.0;
    /* symmetric null: both chambers at the mean of supply and tank */
    r->x[HC_X_P1] = r->x[HC_X_P2] = 0.5 * (p->hydraulics_p_supply + p->hydraulics_p_tank);
    r->noise_v = p->lvdt_noise_rms * rng_gauss(&r->rng);
    r->sat_limits.load_frac = 0.9;         /* 90 % of the supply-to-tank pressure */
    r->sat_limits.cavitation_pa = 1.0e3;   /* within 1 kPa of the vapour-pressure floor */
    r->sat_limits.current_frac = 0.98;     /* the amplifier's current limit */
    r->sat_limits.spool_frac = 0.98;       /* the spool's stroke limit */
}

/* Saturation counters at the end of a control period (see hc_sat_limits). */
static void count_saturation(hc_rig *r)
{
    const hc_rig_params *p = &r->p;
    const hc_sat_limits *l = &r->sat_limits;
    double p1 = r->x[HC_X_P1], p2 = r->x[HC_X_P2];
    double span = r->supply_scale * p->hydraulics_p_supply - p->hydraulics_p_tank;
    r->sat.periods++;
    if (fabs(p1 - p2) >= l->load_frac * span) r->sat.load++;
    if ((p1 < p2 ? p1 : p2) <= p->hydraulics_p_min + l->cavitation_pa) r->sat.cavitation++;
    if (fabs(r->x[HC_X_I]) >= l->current_frac * p->amplifier_i_max) r->sat.current++;
    if (fabs(r->x[HC_X_S]) >= l->spool_frac * p->valve_x_spool_max) r->sat.spool++;
}

/* What drives the set-point over a control period: held (the DAC's zero-order hold) or the
 * analyzer's continuous sine A sin(w (t - t0)). */
typedef struct {
    int sine;
    double v, amp, w, t0;
} hc_drive;

static double drive_at(const hc_drive *d, double t)
{
    return d->sine ? d->amp * sin(d->w * (t - d->t0)) : d->v;
}

static void clamp_state(hc_rig *r)
{
    const hc_rig_params *p = &r->p;
    r->x[HC_X_S] = clamp(r->x[HC_X_S], -p->valve_x_spool_max, p->valve_x_spool_max);
    if (r->x[HC_X_P1] < p->hydraulics_p_min) r->x[HC_X_P1] = p->hydraulics_p_min;
    if (r->x[HC_X_P2] < p->hydraulics_p_min) r->x[HC_X_P2] = p->hydraulics_p_min;
    if (fabs(r->x[HC_X_P]) > p->actuator_half_stroke) r->stop_hits++;
}

/* The first integrator (integrator_scheme 1): classical RK4, integrator_substeps equal steps,
 * the set-point taken at each sub-step's midpoint and the LVDT noise (Ornstein-Uhlenbeck,
 * exact discretisation) drawn per sub-step, both held over the sub-step.  Kept so that a rig
 * file written before scheme 2 gives the numbers it gave then (to rounding: the shared right-hand
 * side's tanh and Stribeck evaluations changed in the last bits; 8e-16 relative on a 12.5 s run of
 * the default rig against main a23f594's build). */
static void advance_rk4(hc_rig *r, const hc_drive *d)
{
    const hc_rig_params *p = &r->p;
    int nsub = (int)p->integrator_substeps;
    double h = p->integrator_dt / nsub;
    double wn = 6.283185307179586 * p->lvdt_noise_bandwidth;
    double an = exp(-wn * h), bn = p->lvdt_noise_rms * sqrt(1.0 - an * an);
    double k1[HC_NX], k2[HC_NX], k3[HC_NX], k4[HC_NX], xt[HC_NX];
    double tp = r->t;
    hc_inputs u;
    for (int s = 0; s < nsub; s++) {
        u.v3m = d->sine ? d->amp * sin(d->w * (tp + (s + 0.5) * h - d->t0)) : d->v;
        r->noise_v = an * r->noise_v + bn * rng_gauss(&r->rng);
        u.noise_v = r->noise_v;
        double tm = r->t + 0.5 * h;
        u.p_supply = r->supply_scale * p->hydraulics_p_supply
                   * (1.0 + p->hydraulics_ripple_rel
                            * sin(6.283185307179586 * p->hydraulics_ripple_freq * tm + r->ripple_phase));
        rhs(p, &u, r->x, k1);
        for (int k = 0; k < HC_NX; k++) xt[k] = r->x[k] + 0.5 * h * k1[k];
        rhs(p, &u, xt, k2);
        for (int k = 0; k < HC_NX; k++) xt[k] = r->x[k] + 0.5 * h * k2[k];
        rhs(p, &u, xt, k3);
        for (int k = 0; k < HC_NX; k++) xt[k] = r->x[k] + h * k3[k];
        rhs(p, &u, xt, k4);
        for (int k = 0; k < HC_NX; k++)
            r->x[k] += h / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]);
        clamp_state(r);
        r->t += h;
    }
    r->steps += (uint64_t)nsub;
}

/* The LVDT noise's sample grid inside a control period: HC_NOISE_SUB Ornstein-Uhlenbeck samples
 * (exact discretisation), each held over dt / HC_NOISE_SUB.  10 is the grid scheme 1 draws with
 * its 10 sub-steps, so both schemes see the same noise process and, for a seed, the same
 * realisation (scheme 2's steps need not align with the grid). */
#define HC_NOISE_SUB 10

/* Inputs at time t0 + tau of the period [t0, t0 + dt]: set-point and ripple at that time, the
 * noise sample held over the grid interval that contains it. */
static void inputs_at(const hc_rig *r, const hc_drive *d, double t0, double tau, const double *noise,
                      double p_supply, hc_inputs *u)
{
    int k = (int)(tau * HC_NOISE_SUB / r->p.integrator_dt);
    if (k > HC_NOISE_SUB - 1) k = HC_NOISE_SUB - 1;
    if (k < 0) k = 0;
    u->v3m = drive_at(d, t0 + tau);
    u->noise_v = noise[k];
    u->p_supply = p_supply;
}

/* Largest |eigenvalue| of the model's Jacobian near the state x over the next period, bounded
 * block by block (rad/s): the linear fast modes (coil, armature, LVDT filter), each chamber's
 * orifice-and-compliance pole d(dP/dt)/dP at the smallest pressure drop the period can reach,
 * the smoothed friction's and the end stop's slopes over the mass. */
static double stiffness(const hc_rig *r, double p_supply)
{
    const hc_rig_params *p = &r->p;
    const double *x = r->x;
    double wa = 6.283185307179586 * p->valve_f_armature;
    double rho = 1.0 / p->amplifier_tau_coil;
    if (wa > rho) rho = wa;
    /* LVDT filter: Cauchy-type bound on its poles' magnitude */
    double wl = fmax(p->lvdt_a2, fmax(p->lvdt_a1 / p->lvdt_a2, p->lvdt_a0 / p->lvdt_a1));
    if (wl > rho) rho = wl;
    double cdw = p->valve_c_d * p->valve_w_area, k_or = sqrt(2.0 / p->hydraulics_rho);
    double dpl2 = p->valve_dp_laminar * p->valve_dp_laminar;
    double open = p->valve_x_leak + fabs(x[HC_X_S]);
    double a = p->actuator_area, dt = p->integrator_dt;
    for (int c = 0; c < 2; c++) {
        double pc = x[c == 0 ? HC_X_P1 : HC_X_P2];
        double vol = p->hydraulics_v_dead + a * (p->actuator_half_stroke + (c == 0 ? x[HC_X_P] : -x[HC_X_P]));
        if (vol < 0.5 * p->hydraulics_v_dead) vol = 0.5 * p->hydraulics_v_dead;
        double pcb = pc > p->hydraulics_p_min ? pc : p->hydraulics_p_min;
        double beta = chamber_beta(p, pcb);
        /* the pressure may move by this much in a period: take the orifice slope
         * (dp^2/2 + dp_l^2) / (dp^2 + dp_l^2)^(5/4), largest at dp = 0, at the nearest drop */
        double reach = fabs(beta / vol * (open * cdw * k_or * sqrt(fabs(p_supply - p->hydraulics_p_tank))
                                          + a * fabs(x[HC_X_V]))) * dt;
        double slope = 0.0;
        for (int side = 0; side < 2; side++) {
            double dp = fabs(side == 0 ? p_supply - pc : pc - p->hydraulics_p_tank) - reach;
            if (dp < 0.0) dp = 0.0;
            double q = dp * dp + dpl2;
            slope += (0.5 * dp * dp + dpl2) / (q * sqrt(sqrt(q)));
        }
        double lam = beta / vol * (cdw * k_or * open * slope + p->hydraulics_c_leak);
        if (lam > rho) rho = lam;
    }
    double m = p->actuator_mass;
    double lam_f = (p->actuator_f_static / p->actuator_v_smooth + p->actuator_b_viscous) / m;
    if (lam_f > rho) rho = lam_f;
    if (fabs(x[HC_X_P]) + fabs(x[HC_X_V]) * dt > p->actuator_half_stroke) {
        double ws = sqrt(p->actuator_k_stop / m) + p->actuator_c_stop / m;
        if (ws > rho) rho = ws;
    }
    return rho;
}

#define HC_RK4_STABLE 2.5   /* h |lambda| kept below this (RK4's real-axis limit is 2.785) */

/* Continuous-input RK4 (integrator_scheme 2, the default rig's integrator): the set-point
 * (the analyzer's sine, or the DAC's held value) and the pump ripple taken at each stage's own
 * time, so that the deterministic inputs are smooth inside a period and RK4 keeps its fourth
 * order on them; the LVDT noise on scheme 1's grid (HC_NOISE_SUB); the step count per period is integrator_substeps, raised where the
 * stiffness bound above says h |lambda| would exceed HC_RK4_STABLE. */
static void advance_rk4c(hc_rig *r, const hc_drive *d)
{
    const hc_rig_params *p = &r->p;
    double dt = p->integrator_dt;
    double wn = 6.283185307179586 * p->lvdt_noise_bandwidth, hn = dt / HC_NOISE_SUB;
    double an = exp(-wn * hn), bn = p->lvdt_noise_rms * sqrt(1.0 - an * an);
    double noise[HC_NOISE_SUB];
    for (int k = 0; k < HC_NOISE_SUB; k++) {
        r->noise_v = an * r->noise_v + bn * rng_gauss(&r->rng);
        noise[k] = r->noise_v;
    }
    double ps_max = r->supply_scale * p->hydraulics_p_supply * (1.0 + p->hydraulics_ripple_rel);
    double need = ceil(dt * stiffness(r, ps_max) / HC_RK4_STABLE);
    int nsub = (int)p->integrator_substeps;
    if (need > nsub) nsub = need > HC_MAX_SUBSTEPS ? HC_MAX_SUBSTEPS : (int)need;
    double h = dt / nsub, t0 = r->t;
    double k1[HC_NX], k2[HC_NX], k3[HC_NX], k4[HC_NX], xt[HC_NX];
    /* pump ripple at the stage times t0 + j h / 2: sin(theta0 + j delta) by rotation from the
     * period's start (exact to rounding, restarted every period) */
    double ps = r->supply_scale * p->hydraulics_p_supply, rel = p->hydraulics_ripple_rel;
    double rs = 0.0, rc = 1.0;
    if (rel != 0.0) {
        double wr = 6.283185307179586 * p->hydraulics_ripple_freq;
        if (r->rip_nsub != nsub) {
            r->rip_cd = cos(0.5 * wr * h);
            r->rip_sd = sin(0.5 * wr * h);
            r->rip_nsub = nsub;
        }
        rs = sin(wr * t0 + r->ripple_phase);
        rc = cos(wr * t0 + r->ripple_phase);
    }
    hc_inputs u0, um, u1;
    inputs_at(r, d, t0, 0.0, noise, ps * (1.0 + rel * rs), &u0);
    for (int s = 0; s < nsub; s++) {
        double tau = s * h, t;
        t = rs * r->rip_cd + rc * r->rip_sd; rc = rc * r->rip_cd - rs * r->rip_sd; rs = t;
        inputs_at(r, d, t0, tau + 0.5 * h, noise, ps * (1.0 + rel * rs), &um);
        t = rs * r->rip_cd + rc * r->rip_sd; rc = rc * r->rip_cd - rs * r->rip_sd; rs = t;
        inputs_at(r, d, t0, s + 1 == nsub ? dt : tau + h, noise, ps * (1.0 + rel * rs), &u1);
        rhs(p, &u0, r->x, k1);
        for (int k = 0; k < HC_NX; k++) xt[k] = r->x[k] + 0.5 * h * k1[k];
        rhs(p, &um, xt, k2);
        for (int k = 0; k < HC_NX; k++) xt[k] = r->x[k] + 0.5 * h * k2[k];
        rhs(p, &um, xt, k3);
        for (int k = 0; k < HC_NX; k++) xt[k] = r->x[k] + h * k3[k];
        rhs(p, &u1, xt, k4);
        for (int k = 0; k < HC_NX; k++)
            r->x[k] += h / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]);
        clamp_state(r);
        u0 = u1;
    }
    r->steps += (uint64_t)nsub;
    if (nsub > (int)p->integrator_substeps) r->stiff_periods++;
    r->t = t0 + dt;
}

/* Advance one control period with the set-point given by d. */
static void advance(hc_rig *r, const hc_drive *d)
{
    if (r->p.integrator_scheme == 2.0)
        advance_rk4c(r, d);
    else
        advance_rk4(r, d);
    count_saturation(r);
}

static void fill_out(const hc_rig *r, hc_rig_out *out)
{
    const hc_rig_params *p = &r->p;
    double counts = floor(r->x[HC_X_P] / p->encoder_resolution + 0.5);
    out->encoder_counts = (int64_t)counts;
    out->encoder_m = counts * p->encoder_resolution;
    out->lvdt_m = r->x[HC_X_LVDT0] + r->noise_v / p->amplifier_k_xu;
    out->position_m = r->x[HC_X_P];
    out->velocity_m_s = r->x[HC_X_V];
    out->current_a = r->x[HC_X_I];
    out->spool_m = r->x[HC_X_S];
    out->p1_pa = r->x[HC_X_P1];
    out->p2_pa = r->x[HC_X_P2];
}

void hc_rig_step(hc_rig *r, double v3m, hc_rig_out *out)
{
    hc_drive d = {0, v3m, 0.0, 0.0, 0.0};
    advance(r, &d);
    if (out) fill_out(r, out);
}

void hc_rig_run_sine(hc_rig *r, double amplitude_m, double freq_hz, double t0, int64_t n,
                     double *lvdt_m, double *setpoint_m)
{
    hc_drive d = {1, 0.0, amplitude_m, 6.283185307179586 * freq_hz, t0};
    hc_rig_out o;
    for (int64_t k = 0; k < n; k++) {
        advance(r, &d);
        fill_out(r, &o);
        if (lvdt_m) lvdt_m[k] = o.lvdt_m;
        if (setpoint_m) setpoint_m[k] = amplitude_m * sin(d.w * (r->t - t0));
    }
}

void hc_rig_run(hc_rig *r, const double *v3m, int64_t n,
                double *lvdt_m, double *encoder_m, double *position_m)
{
    hc_rig_out o;
    for (int64_t k = 0; k < n; k++) {
        hc_rig_step(r, v3m[k], &o);
        if (lvdt_m) lvdt_m[k] = o.lvdt_m;
        if (encoder_m) encoder_m[k] = o.encoder_m;
        if (position_m) position_m[k] = o.position_m;
    }
}

int64_t hc_rig_sos_loop(hc_rig *r, const double *sos, int n_sections, double *z, double u_limit_m,
                        const double *ref_m, int64_t n, double y_bound_m, double *y_m, double *e_m,
                        int *stopped)
{
    hc_rig_out o;
    double y = *y_m;
    *stopped = 0;
    for (int64_t k = 0; k < n; k++) {
        const double e = ref_m[k] - y;
        double x = e + 0.0;                 /* the controller's e + u_rc, with no plug-in */
        e_m[k] = e;
        for (int i = 0; i < n_sections; i++) {
            const double *c = sos + 5 * i;
            double *s = z + 2 * i;
            const double ys = c[0] * x + s[0];
            s[0] = c[1] * x - c[3] * ys + s[1];
            s[1] = c[2] * x - c[4] * ys;
            x = ys;
        }
        /* the DAC range; a NaN passes, as numpy's clip lets it */
        const double u = x < -u_limit_m ? -u_limit_m : (x > u_limit_m ? u_limit_m : x);
        hc_rig_step(r, u, &o);
        y = o.encoder_m;
        if (!isfinite(y) || fabs(y) > y_bound_m || r->stop_hits) {
            *y_m = y;
            *stopped = 1;
            return k + 1;
        }
    }
    *y_m = y;
    return n;
}

void hc_rig_derivatives(const hc_rig *r, double v3m, double *dx)
{
    hc_inputs u;
    u.v3m = v3m;
    u.noise_v = 0.0;
    u.p_supply = r->supply_scale * r->p.hydraulics_p_supply;
    rhs(&r->p, &u, r->x, dx);
}

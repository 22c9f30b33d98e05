/*
 * rig.h - nonlinear model of the servovalve-driven electrohydraulic actuator.
 *
 * Input: v_3m, the analog loop's set-point in metres (paper Fig. 1).
 * Outputs per control period: the laser encoder reading (quantised) and the
 * LVDT output x_amLVDT (metres, with electrical noise), as the paper's rig
 * offers them.  SI units throughout.
 *
 * One implementation serves identification, closed-loop simulation and the
 * emulator: Python calls it through cffi, the emulator links it directly.
 */
#ifndef HC_RIG_H
#define HC_RIG_H

#include <stdint.h>

#define HC_MAX_SUBSTEPS 1000

/* Parameters: one field per TOML entry, named <section>_<key>.  The Python
 * loader fills this struct by name, so the two cannot drift. */
typedef struct {
    double amplifier_k_p;          /* V/V   analog proportional gain          */
    double amplifier_k_xu;         /* V/m   LVDT gain                         */
    double amplifier_k_a;          /* A/V   transconductance                  */
    double amplifier_i_max;        /* A     current limit                     */
    double amplifier_tau_coil;     /* s     coil current time constant        */
    double lvdt_a2;                /* 1/s   eq. (1) s^2 coefficient           */
    double lvdt_a1;                /* 1/s^2 eq. (1) s coefficient             */
    double lvdt_a0;                /* 1/s^3 eq. (1) constant (= DC gain num)  */
    double lvdt_noise_rms;         /* V     electrical noise at the output    */
    double lvdt_noise_bandwidth;   /* Hz    corner of the noise spectrum      */
    double valve_k_torque;         /* m/A   flapper travel per coil current   */
    double valve_k_feedback;       /* 1     flapper travel per spool travel   */
    double valve_f_armature;       /* Hz    armature/flapper natural freq.    */
    double valve_zeta_armature;    /* 1     armature/flapper damping          */
    double valve_x_flapper_max;    /* m     flapper travel to the nozzle      */
    double valve_k_pilot;          /* 1/s   spool speed per flapper travel    */
    double valve_x_spool_max;      /* m     spool stroke limit                */
    double valve_w_area;           /* m     metering edge area gradient       */
    double valve_c_d;              /* 1     discharge coefficient             */
    double valve_x_leak;           /* m     equivalent null opening per edge  */
    double valve_null_width;       /* m     null region half-width            */
    double valve_null_gain_deficit;/* 1     flow gain lost at null (0..1)     */
    double valve_dp_laminar;       /* Pa    laminar/turbulent transition      */
    double hydraulics_p_supply;    /* Pa    supply pressure                   */
    double hydraulics_p_tank;      /* Pa    return pressure                   */
    double hydraulics_ripple_rel;  /* 1     pump ripple, relative amplitude   */
    double hydraulics_ripple_freq; /* Hz    pump ripple frequency             */
    double hydraulics_rho;         /* kg/m3 oil density                       */
    double hydraulics_beta;        /* Pa    effective bulk modulus            */
    double hydraulics_v_dead;      /* m3    dead volume per side              */
    double hydraulics_c_leak;      /* m3/(s Pa) cross-piston leakage          */
    double hydraulics_p_min;       /* Pa    lowest chamber pressure (vapour)  */
    double hydraulics_air_fraction;/* 1     free air by volume at atmospheric p */
    double hydraulics_air_polytropic;/* 1   polytropic index of the free air  */
    double actuator_area;          /* m2    piston annulus area               */
    double actuator_half_stroke;   /* m     end stop position                 */
    double actuator_mass;          /* kg    moving mass                       */
    double actuator_b_viscous;     /* N s/m viscous friction                  */
    double actuator_f_coulomb;     /* N     Coulomb friction                  */
    double actuator_f_static;      /* N     breakaway friction                */
    double actuator_v_stribeck;    /* m/s   Stribeck velocity                 */
    double actuator_v_smooth;      /* m/s   velocity that smooths sgn(v)      */
    double actuator_k_stop;        /* N/m   end stop stiffness                */
    double actuator_c_stop;        /* N s/m end stop damping                  */
    double encoder_resolution;     /* m     laser encoder count               */
    double integrator_dt;          /* s     control period                    */
    double integrator_substeps;    /* 1     RK4 steps per control period (scheme 2: at least) */
    double integrator_scheme;      /* 1     1: RK4, inputs held per sub-step (the first one);
                                    *       2: RK4, inputs continuous, stiffness-aware steps */
} hc_rig_params;

enum {
    HC_X_LVDT0 = 0, HC_X_LVDT1, HC_X_LVDT2, /* LVDT filter states (phase var.) */
    HC_X_I,                                /* coil current, A                  */
    HC_X_F, HC_X_FDOT,                     /* flapper travel m, m/s            */
    HC_X_S,                                /* spool position, m                */
    HC_X_P1, HC_X_P2,                      /* chamber pressures, Pa            */
    HC_X_P, HC_X_V,                        /* piston position m, velocity m/s  */
    HC_NX
};

/* Where a run saturates the rig (counted once per control period, at its end, by every
 * engine that steps the rig; sim/verdicts.py turns the counts into the runs' warnings).
 * hc_rig_init sets the limits below; a caller may change them before the run. */
typedef struct {
    double load_frac;        /* |P1 - P2| >= load_frac (P_s - P_t): load pressure near supply */
    double cavitation_pa;    /* min(P1, P2) <= p_min + cavitation_pa: at the cavitation floor */
    double current_frac;     /* |i| >= current_frac i_max: coil current at its limit          */
    double spool_frac;       /* |x_s| >= spool_frac x_spool_max: spool at its stroke limit     */
} hc_sat_limits;

typedef struct {
    uint64_t periods;        /* control periods run since init                  */
    uint64_t load;           /* periods ending with the load pressure near supply */
    uint64_t cavitation;     /* ... with a chamber at the cavitation floor       */
    uint64_t current;        /* ... with the coil current at its limit           */
    uint64_t spool;          /* ... with the spool at its stroke limit           */
} hc_sat_counts;

typedef struct {
    hc_rig_params p;
    double x[HC_NX];
    double t;               /* s, simulated time                              */
    uint64_t rng;           /* noise generator state (seeded)                 */
    double noise_v;         /* V, current LVDT noise sample                   */
    double ripple_phase;    /* rad, pump ripple phase (seeded)                */
    double supply_scale;    /* 1, fault injection: supply pressure factor     */
    uint32_t stop_hits;     /* sub-steps spent inside an end stop             */
    uint64_t steps;         /* integrator steps since init                    */
    uint64_t stiff_periods; /* scheme 2: periods the stiffness bound added steps to */
    int rip_nsub;           /* scheme 2: sub-step count the ripple rotation below is for */
    double rip_cd, rip_sd;  /* cos, sin of the ripple's phase advance over half a sub-step */
    hc_sat_limits sat_limits; /* what counts as saturated (set by hc_rig_init) */
    hc_sat_counts sat;      /* saturation counters since init                 */
} hc_rig;

typedef struct {
    double encoder_m;       /* laser encoder reading, quantised, m            */
    int64_t encoder_counts; /* the same in counts                             */
    double lvdt_m;          /* LVDT output / K_xu including noise, m          */
    double position_m;      /* true piston position, m (for tests)            */
    double velocity_m_s;    /* true piston velocity                           */
    double current_a;       /* coil current                                   */
    double spool_m;         /* spool position                                 */
    double p1_pa, p2_pa;    /* chamber pressures                              */
} hc_rig_out;

/* Validate parameters; returns 0 or a negative index of the offending field. */
int hc_rig_check(const hc_rig_params *p);
/* Reset to the hydraulic equilibrium at null with the given seed. */
void hc_rig_init(hc_rig *r, const hc_rig_params *p, uint64_t seed);
/* Advance one control period with the set-point held (zero-order hold). */
void hc_rig_step(hc_rig *r, double v3m, hc_rig_out *out);
/* Signal-generator drive: v_3m = A sin(2 pi f (t - t0)) evaluated at every
 * sub-step (a continuous sine, as a signal analyzer's source); stores the
 * LVDT output and the set-point at the end of each period. */
void hc_rig_run_sine(hc_rig *r, double amplitude_m, double freq_hz, double t0, int64_t n,
                     double *lvdt_m, double *setpoint_m);
/* Run n periods: arrays may be NULL when not wanted. */
void hc_rig_run(hc_rig *r, const double *v3m, int64_t n,
                double *lvdt_m, double *encoder_m, double *position_m);

/* The validation's closed loop (sim.experiments.validate.sensitivity_sweep), n periods, the same
 * operations in the same order as its Python loop (bit for bit; tests/test_validate_c.py):
 *   e[k] = ref[k] - y;  u = clip(K_fb(e + 0.0), +-u_limit);  y = encoder reading after the period,
 * K_fb the cascade of n_sections biquads, rows {b0, b1, b2, a1, a2}, transposed direct form II
 * (generator.reference.blocks.SosFilter), its state z (2 per section) carried in and out.
 * y_m: the reading the first period starts from, on return the last one.  Stops after the first
 * period whose reading is not finite, exceeds y_bound_m in magnitude, or comes with an end-stop
 * hit since init (*stopped = 1, else 0); returns the periods run. */
int64_t hc_rig_sos_loop(hc_rig *r, const double *sos, int n_sections, double *z, double u_limit_m,
                        const double *ref_m, int64_t n, double y_bound_m, double *y_m, double *e_m,
                        int *stopped);

/* Flows into chambers 1 and 2 (m^3/s) at spool position xs and the given
 * pressures: the main stage's metering law on its own, for tests. */
void hc_rig_valve_flows(const hc_rig_params *p, double xs, double p1, double p2, double ps,
                        double *q1, double *q2);
/* State derivative at the current state, noise and ripple off (for tests). */
void hc_rig_derivatives(const hc_rig *r, double v3m, double *dx);

#endif

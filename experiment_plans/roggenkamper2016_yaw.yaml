# The experiment of Roggenkamper et al., "Objective ARX Model Order Selection for
# Multi-Channel Human Operator Identification" (yaw attitude tracking in the SIMONA simulator).
# This file is the one source of truth for the paper's Tables 1-4 in hoexp.
name: roggenkamper2016_yaw
description: >
  Compensatory yaw tracking of a double integrator with washout-filtered yaw motion (C0-C3)
  and a pursuit display without motion (P0). Five subjects, Latin-square order (Table 3).
seed: 2016

conditions:                       # Table 1
  C0: {display: compensatory, motion: {k_mf: 0.0}, description: "no motion"}
  C1: {display: compensatory, motion: {k_mf: 0.5, break_frequency_rad_s: 0.5}, description: "low-fidelity motion"}
  C2: {display: compensatory, motion: {k_mf: 1.0, break_frequency_rad_s: 0.5}, description: "high-fidelity motion"}
  C3: {display: compensatory, motion: {k_mf: 1.0, break_frequency_rad_s: 0.0}, description: "perfect (one-to-one) motion"}
  P0: {display: pursuit, motion: {k_mf: 0.0}, description: "pursuit display, no motion"}

forcing:                          # Table 2; omega = n * 2 pi / 81.92 s; f_d as its effect on x
  disturbance:
    - {n: 5,   omega_rad_s: 0.383,  amplitude_deg: 2.057, phase_rad: -0.269}
    - {n: 11,  omega_rad_s: 0.844,  amplitude_deg: 1.555, phase_rad: 4.016}
    - {n: 23,  omega_rad_s: 1.764,  amplitude_deg: 0.775, phase_rad: -0.806}
    - {n: 37,  omega_rad_s: 2.838,  amplitude_deg: 0.395, phase_rad: 4.938}
    - {n: 51,  omega_rad_s: 3.912,  amplitude_deg: 0.240, phase_rad: 5.442}
    - {n: 71,  omega_rad_s: 5.446,  amplitude_deg: 0.146, phase_rad: 2.274}
    - {n: 101, omega_rad_s: 7.747,  amplitude_deg: 0.091, phase_rad: 1.636}
    - {n: 137, omega_rad_s: 10.508, amplitude_deg: 0.066, phase_rad: 2.973}
    - {n: 171, omega_rad_s: 13.116, amplitude_deg: 0.055, phase_rad: 3.429}
    - {n: 226, omega_rad_s: 17.334, amplitude_deg: 0.047, phase_rad: 3.486}
  target:
    - {n: 6,   omega_rad_s: 0.460,  amplitude_deg: 2.139, phase_rad: 1.288}
    - {n: 13,  omega_rad_s: 0.997,  amplitude_deg: 1.496, phase_rad: 6.089}
    - {n: 27,  omega_rad_s: 2.071,  amplitude_deg: 0.675, phase_rad: 5.507}
    - {n: 41,  omega_rad_s: 3.145,  amplitude_deg: 0.363, phase_rad: 1.734}
    - {n: 53,  omega_rad_s: 4.065,  amplitude_deg: 0.244, phase_rad: 2.019}
    - {n: 73,  omega_rad_s: 5.599,  amplitude_deg: 0.151, phase_rad: 0.441}
    - {n: 103, omega_rad_s: 7.900,  amplitude_deg: 0.096, phase_rad: 5.175}
    - {n: 139, omega_rad_s: 10.661, amplitude_deg: 0.070, phase_rad: 3.415}
    - {n: 194, omega_rad_s: 14.880, amplitude_deg: 0.055, phase_rad: 1.066}
    - {n: 229, omega_rad_s: 17.564, amplitude_deg: 0.050, phase_rad: 3.479}

timing:
  tick_rate_hz: 100
  measurement_window_s: 81.92     # T_m, also the forcing-function base period
  run_in_s: 8.0                   # recorded, marked outside the window
  fade_in_s: 2.0                  # forcing functions fade in during the run-in
  fade_out_s: 0.0

controlled_element:
  gain_kc: 10.0                   # not given by the paper; see docs/simulated-pilot.md

stick: {limit_deg: 15.0, gain: 1.0, dead_zone_deg: 0.0}

platform:
  delay_s: 0.030                  # SIMONA motion-system delay (paper ref. 27)
  silence_timeout_s: 0.100

design:                           # Table 3
  subjects: ["1", "2", "3", "4", "5"]
  latin_square:
    - [C0, P0, C1, C2, C3]
    - [C2, C1, C3, P0, C0]
    - [C1, C0, C2, C3, P0]
    - [C3, C2, P0, C0, C1]
    - [P0, C3, C0, C1, C2]

training:                         # "until control performance reached a consistent level"
  min_runs: 3
  max_runs: 8
  consistency_runs: 3
  max_relative_spread: 0.10
  measurement_runs: 5

simulated_pilot:
  remnant: {omega_n_rad_s: 12.7, zeta_n: 0.26, f_n: 0.15}
  parameters:                     # Table 4 (means over the five subjects)
    C0: {k_pe: 0.1240, t_lead_s: 1.3740, tau_e_s: 0.2448, omega_nm_rad_s: 10.7348, zeta_nm: 0.2359}
    C1: {k_pe: 0.2776, t_lead_s: 0.5876, k_px: 0.2086, tau_e_s: 0.2779, tau_x_s: 0.0891, omega_nm_rad_s: 11.2129, zeta_nm: 0.1668}
    C2: {k_pe: 0.3747, t_lead_s: 0.3268, k_px: 0.1795, tau_e_s: 0.3003, tau_x_s: 0.1072, omega_nm_rad_s: 11.7693, zeta_nm: 0.1867}
    C3: {k_pe: 0.2899, t_lead_s: 0.3662, k_px: 0.1767, tau_e_s: 0.3168, tau_x_s: 0.1223, omega_nm_rad_s: 11.8858, zeta_nm: 0.1406}
    P0: {k_pe: 0.1107, t_lead_s: 1.2971, k_px: 0.0381, tau_e_s: 0.2638, tau_x_s: 0.1995, omega_nm_rad_s: 10.6939, zeta_nm: 0.2234}

analysis:
  resample_hz: 25
  grid: {n_a: [1, 7], n_be: [1, 8], n_ke: [0, 12], n_bx: [0, 5], n_kx: [0, 9]}   # Fig. 4: 43,680 models
  c_values: [1, 3, 5, 10, 20, 30, 50]

display:
  full_scale_deg: 10.0

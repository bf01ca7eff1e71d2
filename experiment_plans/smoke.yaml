# Smoke plan: the paper's experiment shrunk to about two minutes of real time.
# Conditions C0 and C3, 20.48 s measurement windows on their own base period
# (omega_m = 2 pi / 20.48 s) with distinct integer multiples spanning the paper's
# 0.3-18 rad/s band, 1 training + 2 measurement runs per condition.
name: smoke
description: Two-condition, short-run version of roggenkamper2016_yaw for demos and CI.
seed: 7

conditions:
  C0: {display: compensatory, motion: {k_mf: 0.0}, description: "no motion"}
  C3: {display: compensatory, motion: {k_mf: 1.0, break_frequency_rad_s: 0.0}, description: "perfect (one-to-one) motion"}

forcing:                          # amplitudes and phases of Table 2 on the shorter base period
  disturbance:
    - {n: 1,  amplitude_deg: 2.057, phase_rad: -0.269}
    - {n: 3,  amplitude_deg: 1.555, phase_rad: 4.016}
    - {n: 6,  amplitude_deg: 0.775, phase_rad: -0.806}
    - {n: 9,  amplitude_deg: 0.395, phase_rad: 4.938}
    - {n: 13, amplitude_deg: 0.240, phase_rad: 5.442}
    - {n: 18, amplitude_deg: 0.146, phase_rad: 2.274}
    - {n: 25, amplitude_deg: 0.091, phase_rad: 1.636}
    - {n: 34, amplitude_deg: 0.066, phase_rad: 2.973}
    - {n: 43, amplitude_deg: 0.055, phase_rad: 3.429}
    - {n: 57, amplitude_deg: 0.047, phase_rad: 3.486}
  target:
    - {n: 2,  amplitude_deg: 2.139, phase_rad: 1.288}
    - {n: 4,  amplitude_deg: 1.496, phase_rad: 6.089}
    - {n: 7,  amplitude_deg: 0.675, phase_rad: 5.507}
    - {n: 10, amplitude_deg: 0.363, phase_rad: 1.734}
    - {n: 14, amplitude_deg: 0.244, phase_rad: 2.019}
    - {n: 19, amplitude_deg: 0.151, phase_rad: 0.441}
    - {n: 26, amplitude_deg: 0.096, phase_rad: 5.175}
    - {n: 35, amplitude_deg: 0.070, phase_rad: 3.415}
    - {n: 48, amplitude_deg: 0.055, phase_rad: 1.066}
    - {n: 58, amplitude_deg: 0.050, phase_rad: 3.479}

timing: {tick_rate_hz: 100, measurement_window_s: 20.48, run_in_s: 2.0, fade_in_s: 1.0}

controlled_element: {gain_kc: 10.0}
stick: {limit_deg: 15.0, gain: 1.0}
platform: {delay_s: 0.030}

design:
  subjects: ["1", "2"]
  latin_square:
    - [C0, C3]
    - [C3, C0]

training: {min_runs: 1, max_runs: 1, consistency_runs: 1, max_relative_spread: 0.5, measurement_runs: 2}

simulated_pilot:
  remnant: {omega_n_rad_s: 12.7, zeta_n: 0.26, f_n: 0.10}
  parameters:
    C0: {k_pe: 0.1240, t_lead_s: 1.3740, tau_e_s: 0.2448, omega_nm_rad_s: 10.7348, zeta_nm: 0.2359}
    C3: {k_pe: 0.2899, t_lead_s: 0.3662, k_px: 0.1767, tau_e_s: 0.3168, tau_x_s: 0.1223, omega_nm_rad_s: 11.8858, zeta_nm: 0.1406}

analysis:
  c_values: [1, 3, 5, 10, 20]

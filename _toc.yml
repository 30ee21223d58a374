# Table of contents (book/_toc.yml is a symbolic link to this file). Chapters are numbered
# continuously across the numbered parts (Jupyter Book's multitoc numbering), so a figure is
# "Fig. 3.2" wherever it is referred to; the appendices are not numbered. Parts, in order:
#   Warm-up (numbered: 00_one_mode), The replication (numbered: 01-03, 03b, 04, 04b, 05),
#   Your own structure (numbered: 05b_own_structure, with 05c_many_sensors as a section),
#   Beyond the paper (numbered: 06_disturbance_model, 06b_implementation, 06c_loop_as_it_runs,
#   07_uncertainty,
#   07b_predicting_robustness, 08_subspace_accuracy),
#   On your own rig: the lab walkthrough (numbered: rig1_plan_the_experiment ... rig7_commission,
#   the seven steps of a lab on its own rig),
#   Labs (not numbered: the overview, five lab sheets on a seeded mystery rig in labs/, the
#   capstone brief),
#   Appendices (not numbered: course map, hardware, theory, notation, glossary, api,
#   references, changelog, status).
# A part needs at least one chapter: add a part's block when its first page exists.
format: jb-book
root: intro
parts:
  - caption: Warm-up
    numbered: true
    chapters:
      - file: 00_one_mode
  - caption: The replication
    numbered: true
    chapters:
      - file: 01_beam_model
      - file: 02_identification_theory
      - file: 03_identification_experiment
      - file: 03b_model_checks
      - file: 04_lqg_control
      - file: 04b_closed_loop
      - file: 05_replication_report
  - caption: Your own structure
    numbered: true
    chapters:
      - file: 05b_own_structure
        sections:
          - file: 05c_many_sensors
  - caption: Beyond the paper
    numbered: true
    chapters:
      - file: 06_disturbance_model
      - file: 06b_implementation
      - file: 06c_loop_as_it_runs
      - file: 07_uncertainty
      - file: 07b_predicting_robustness
      - file: 08_subspace_accuracy
  - caption: "On your own rig: the lab walkthrough"
    numbered: true
    chapters:
      - file: rig1_plan_the_experiment
      - file: rig2_the_actuated_channel
      - file: rig3_offsets_and_drift
      - file: rig4_validate_and_decide
      - file: rig5_design_for_the_disturbance
      - file: rig6_export_and_test
      - file: rig7_commission
  - caption: Labs
    chapters:
      - file: labs/overview
      - file: labs/lab1_identify
      - file: labs/lab2_validate
      - file: labs/lab3_design
      - file: labs/lab4_loop
      - file: labs/lab5_report
      - file: labs/capstone
  - caption: Appendices
    chapters:
      - file: course
      - file: hardware
      - file: theory_lqr_kalman
      - file: theory_subspace
      - file: notation
      - file: glossary
      - file: api
        sections:
          - file: api/records
          - file: api/signals
          - file: api/subspace
          - file: api/stabilization
          - file: api/metrics
          - file: api/analysis
          - file: api/validation
          - file: api/lqg
          - file: api/loop
          - file: api/budgets
          - file: api/export
          - file: api/certificate
          - file: api/sweeps
          - file: api/datasets
          - file: api/sim/beam
          - file: api/sim/rig
          - file: api/sim/hil
          - file: api/sim/mystery
          - file: api/book/paper
          - file: api/book/protocol
          - file: api/book/studies
          - file: api/book/report
          - file: api/book/plots
          - file: api/book/diagrams
          - file: api/book/views
          - file: api/book/widgets
          - file: api/book/static_explorers
          - file: api/book/own_data
          - file: api/book/ac_estimators
          - file: api/book/grading
      - file: references
      - file: changelog
      - file: status

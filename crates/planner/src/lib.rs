//! PlaNet: the recurrent state-space model and the CEM planner that adds the human-prior costs at decision time (filled by the PlaNet issue).

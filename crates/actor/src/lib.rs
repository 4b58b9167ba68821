//! Actor processes: simulate arms with the current policy and stream transitions to the learners (filled by the distributed-SAC issue).

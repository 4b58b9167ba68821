//! The SAC learner on libtorch: trains from the replay buffer fed over the bus and publishes weights (filled by the distributed-SAC issue).

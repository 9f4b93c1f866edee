//! Simulation stages outside the episode loop: the crowd models.
mod crowd;
mod crowd_data;

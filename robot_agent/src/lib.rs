//! robot_agent

//! edge_servo

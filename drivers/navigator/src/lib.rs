//! Vehicle navigation filter (EKF over DVL, depth and AHRS)

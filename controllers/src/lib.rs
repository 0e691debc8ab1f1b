//! controllers: control laws and LQR. Pure; knows nothing of LCM.

//! drivers: hardware adapters behind one trait, and the driver safety supervisor. No LCM.

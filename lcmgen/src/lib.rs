//! lcmgen: the LCM type language.

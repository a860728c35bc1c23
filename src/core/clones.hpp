#pragma once
// SEGUE_CLONES: hot loops compiled twice, for x86-64-v3 (AVX2, FMA, F16C) and the baseline, and
// chosen at load time (GCC function multiversioning), so one binary runs everywhere at full
// speed. GCC before 11 (Ubuntu 20.04's GCC 9) has no x86-64-v3 and names it by its first CPU,
// Haswell. Other compilers get one baseline version.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 11
#define SEGUE_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#elif defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define SEGUE_CLONES __attribute__((target_clones("arch=haswell", "default")))
#else
#define SEGUE_CLONES
#endif

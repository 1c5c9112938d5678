/*
 * The profiling build's clock and report (fmi2_instance.h, Profile; docs/FMU.md, "Profiling
 * build").  Compiled only with -DWETCLUTCH_PROFILE; the shipped binary has none of it.
 */
#ifdef WETCLUTCH_PROFILE
#define _POSIX_C_SOURCE 200809L
#include "fmi2_instance.h"

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

double profile_now(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}

void profile_start(Instance* inst)
{
    inst->profile.null_step = getenv("WETCLUTCH_PROFILE_NULL_STEP") != NULL;
}

void profile_add(Instance* inst, int which, double since, size_t n_values)
{
    inst->profile.seconds[which] += profile_now() - since;
    inst->profile.calls[which] += 1;
    inst->profile.values[which] += (long)n_values;
}

void profile_report(const Instance* inst)
{
    static const char* const names[PROFILE_N] = {"doStep_compiled", "doStep_python",
                                                 "getReal_buffer", "getReal_python",
                                                 "setReal_buffer", "setReal_python"};
    const char* path = getenv("WETCLUTCH_PROFILE_FILE");
    if (!path || !*path) return;
    FILE* out = fopen(path, "a");
    if (!out) return;
    fputs("{\"instance\": \"", out);
    for (const char* c = inst->instance_name; c && *c; ++c)
        fputc(*c == '"' || *c == '\\' || (unsigned char)*c < 0x20 ? '_' : *c, out);
    fprintf(out, "\", \"null_step\": %d", inst->profile.null_step);
    for (int k = 0; k < PROFILE_N; ++k)
        fprintf(out, ", \"%s\": {\"calls\": %ld, \"values\": %ld, \"seconds\": %.9g}", names[k],
                inst->profile.calls[k], inst->profile.values[k], inst->profile.seconds[k]);
    fputs("}\n", out);
    fclose(out);
}
#else
typedef int wetclutch_profile_unused; /* ISO C: a translation unit is not empty */
#endif

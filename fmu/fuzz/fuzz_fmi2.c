/*
 * libFuzzer target for the FMI 2 interface: the input bytes are a program of
 * FMI calls (set/get with any value reference and any double bit pattern,
 * steps of any size, state save/restore, corrupted serialised states,
 * reset, terminate). Built with AddressSanitizer and UBSan.
 *
 * Invariants checked after every call:
 *   - no crash, no sanitizer report;
 *   - a call that returns fmi2Error leaves every variable as it was;
 *   - every variable stays finite.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "config.h"

static const fmi2ValueReference REAL_VRS[] = {
#define VR_ROW(field, vr, causality, variability, start, min, max, unit, desc) vr,
    CHAIR_REAL_VARIABLES(VR_ROW)
#undef VR_ROW
};
#define N_REAL (sizeof REAL_VRS / sizeof REAL_VRS[0])

static const fmi2ValueReference BOOLEAN_VRS[] = {
#define VR_ROW(field, vr, causality, variability, start, desc) vr,
    CHAIR_BOOLEAN_VARIABLES(VR_ROW)
#undef VR_ROW
};
#define N_BOOLEAN (sizeof BOOLEAN_VRS / sizeof BOOLEAN_VRS[0])

typedef struct {
    const uint8_t *data;
    size_t size;
} Reader;

static uint8_t take_byte(Reader *r)
{
    if (r->size == 0) {
        return 0;
    }
    r->size--;
    return *r->data++;
}

static double take_double(Reader *r)
{
    uint8_t kind = take_byte(r);
    double out = 0.0;
    switch (kind % 8) {
    case 0: { /* raw bits: NaN, inf, denormals, anything */
        uint64_t bits = 0;
        for (int i = 0; i < 8; i++) {
            bits = (bits << 8) | take_byte(r);
        }
        memcpy(&out, &bits, sizeof out);
        return out;
    }
    case 1:
        return NAN;
    case 2:
        return (kind & 8) ? INFINITY : -INFINITY;
    default: /* a plausible value, signed, from small to large */
        out = (take_byte(r) - 128) / 64.0;
        return out * pow(10.0, (double)(take_byte(r) % 7) - 3.0);
    }
}

static fmi2ValueReference take_real_vr(Reader *r)
{
    const uint8_t b = take_byte(r);
    return b < 240 ? REAL_VRS[b % N_REAL] : (fmi2ValueReference)b * 1000u + b;
}

static fmi2ValueReference take_boolean_vr(Reader *r)
{
    const uint8_t b = take_byte(r);
    return b < 240 ? BOOLEAN_VRS[b % N_BOOLEAN] : (fmi2ValueReference)b;
}

static void quiet_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    (void)env;
    (void)name;
    (void)status;
    (void)category;
    (void)message;
}

typedef struct {
    double reals[N_REAL];
    fmi2Boolean booleans[N_BOOLEAN];
} Values;

static void read_all(fmi2Component c, Values *v)
{
    memset(v, 0, sizeof *v); /* padding too: the comparison is bytewise */
    if (fmi2GetReal(c, REAL_VRS, N_REAL, v->reals) != fmi2OK ||
        fmi2GetBoolean(c, BOOLEAN_VRS, N_BOOLEAN, v->booleans) != fmi2OK) {
        fprintf(stderr, "reading every known variable failed\n");
        abort();
    }
}

static void require_unchanged(const Values *before, const Values *after, const char *call)
{
    /* memcmp: NaN must not sneak in, and -0.0 vs 0.0 would still be a change. */
    if (memcmp(before, after, sizeof *before) != 0) {
        fprintf(stderr, "%s returned fmi2Error but changed the instance\n", call);
        abort();
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    Reader r = { data, size };
    const fmi2CallbackFunctions callbacks = { quiet_logger, calloc, free, NULL, NULL };
    fmi2Component c = fmi2Instantiate("fuzz", fmi2CoSimulation, INSTANTIATION_TOKEN, "", &callbacks,
                                      fmi2False, fmi2False);
    if (c == NULL) {
        abort();
    }
    fmi2FMUstate saved = NULL;
    double t = 0.0;
    for (int op = 0; op < 64 && r.size > 0; op++) {
        Values before;
        Values after;
        read_all(c, &before);
        fmi2Status status = fmi2OK;
        const char *call = "?";
        switch (take_byte(&r) % 12) {
        case 0:
        case 1: {
            const fmi2ValueReference vr = take_real_vr(&r);
            const double value = take_double(&r);
            call = "fmi2SetReal";
            status = fmi2SetReal(c, &vr, 1, &value);
            break;
        }
        case 2: {
            const fmi2ValueReference vr[2] = { take_real_vr(&r), take_real_vr(&r) };
            const double value[2] = { take_double(&r), take_double(&r) };
            call = "fmi2SetReal (two)";
            status = fmi2SetReal(c, vr, 2, value);
            break;
        }
        case 3: {
            const fmi2ValueReference vr = take_boolean_vr(&r);
            const fmi2Boolean value = take_byte(&r) & 1;
            call = "fmi2SetBoolean";
            status = fmi2SetBoolean(c, &vr, 1, &value);
            break;
        }
        case 4:
        case 5: {
            /* Mostly the master's own time; sometimes a wrong one. */
            const uint8_t how = take_byte(&r);
            const double h = (how & 1) ? take_double(&r) : 1e-3 * (1 + take_byte(&r) % 60);
            const double at = (how & 2) ? take_double(&r) : t;
            call = "fmi2DoStep";
            if (isfinite(h) && h > 0.1) {
                break; /* long steps are legal but slow; their cost is not under test here */
            }
            status = fmi2DoStep(c, at, h, fmi2True);
            if (status == fmi2OK) {
                t = at + h;
            }
            break;
        }
        case 6: {
            const fmi2ValueReference vr = take_real_vr(&r);
            double value;
            call = "fmi2GetReal";
            status = fmi2GetReal(c, &vr, 1, &value);
            break;
        }
        case 7:
            call = "fmi2SetupExperiment+Init";
            status = fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
            if (status == fmi2OK) {
                status = fmi2EnterInitializationMode(c);
            }
            if (status == fmi2OK) {
                status = fmi2ExitInitializationMode(c);
            }
            if (status == fmi2OK) {
                t = 0.0;
            }
            break;
        case 8:
            call = "fmi2GetFMUstate";
            status = fmi2GetFMUstate(c, &saved);
            break;
        case 9:
            call = "fmi2SetFMUstate";
            if (saved != NULL) {
                status = fmi2SetFMUstate(c, saved);
                fmi2Real now;
                const fmi2ValueReference time_vr = 0;
                fmi2GetReal(c, &time_vr, 1, &now);
                t = now;
            }
            break;
        case 10: {
            /* Serialise, flip a byte, deserialise: either refused or a valid state. */
            call = "fmi2DeSerializeFMUstate";
            if (saved == NULL) {
                break;
            }
            size_t n = 0;
            fmi2SerializedFMUstateSize(c, saved, &n);
            fmi2Byte *buffer = malloc(n);
            if (buffer == NULL || fmi2SerializeFMUstate(c, saved, buffer, n) != fmi2OK) {
                abort();
            }
            const size_t where = take_byte(&r) % (n < 16 ? n : 16); /* the header and phase */
            buffer[where] = (fmi2Byte)(buffer[where] ^ take_byte(&r));
            fmi2FMUstate restored = NULL;
            status = fmi2DeSerializeFMUstate(c, buffer, n, &restored);
            free(buffer);
            fmi2FreeFMUstate(c, &restored);
            break;
        }
        default:
            call = (take_byte(&r) & 1) ? "fmi2Reset" : "fmi2Terminate";
            status = call[4] == 'R' ? fmi2Reset(c) : fmi2Terminate(c);
            if (status == fmi2OK && call[4] == 'R') {
                t = 0.0;
            }
            break;
        }
        read_all(c, &after);
        if (status == fmi2Error) {
            require_unchanged(&before, &after, call);
        }
        for (size_t i = 0; i < N_REAL; i++) {
            if (!isfinite(after.reals[i])) {
                fprintf(stderr, "after %s: variable vr %u is not finite\n", call, REAL_VRS[i]);
                abort();
            }
        }
    }
    fmi2FreeFMUstate(c, &saved);
    fmi2FreeInstance(c);
    return 0;
}

/* FMU states of a native FMU (see fmu_core.h): a copy of the instance (its mode, flags, start time,
 * the reason of a failure, the published values and the model's array), and their bytes: a
 * versioned header naming the model, the build and the FMI version, and a checksum.  No physics. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmu_core.h"

typedef struct {
    char magic[8];
    int mode, built, dirty, failed;
    double t0, applied_at;
    char reason[1024];
    double built_params[N_PARAMETERS];
    double published[N_PUBLISHED];
    double values[MODEL_SIZE];
} Saved;

static const char MAGIC[8] = {'M', 'B', 'E', 'J', 'S', 'A', 'V', 'D'};

static void save(const Instance *inst, Saved *s)
{
    memcpy(s->magic, MAGIC, 8);
    s->mode = inst->mode;
    s->built = inst->built;
    s->dirty = inst->dirty;
    s->applied_at = inst->applied_at;
    s->failed = inst->failed;
    s->t0 = inst->t0;
    memcpy(s->reason, inst->reason, sizeof s->reason);
    memcpy(s->built_params, inst->built_params, sizeof s->built_params);
    memcpy(s->published, inst->published, sizeof s->published);
    memcpy(s->values, inst->values, sizeof s->values);
}

Status core_get_state(Instance *inst, void **state)
{
    const char *fn = inst->fmi_version == 2 ? "fmi2GetFMUstate" : "fmi3GetFMUState";
    if (core_allowed(inst, fn, MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_STEP_FAILED | MODE_TERMINATED |
                                   MODE_ERROR))
        return ST_ERROR;
    if (!state) {
        core_log(inst, ST_ERROR, "%s: the state pointer is NULL", fn);
        return ST_ERROR;
    }
    Saved *s = *state;
    if (s && memcmp(s->magic, MAGIC, 8) != 0) {
        core_log(inst, ST_ERROR, "%s: the state to overwrite is not a state of this FMU", fn);
        return ST_ERROR;
    }
    if (!s) {
        s = inst->alloc(1, sizeof(Saved));
        if (!s) {
            core_log(inst, ST_ERROR, "%s: out of memory", fn);
            return ST_ERROR;
        }
    }
    save(inst, s);
    *state = s;
    return ST_OK;
}

Status core_set_state(Instance *inst, const void *state)
{
    const char *fn = inst->fmi_version == 2 ? "fmi2SetFMUstate" : "fmi3SetFMUState";
    if (core_allowed(inst, fn, MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_STEP_FAILED | MODE_TERMINATED |
                                   MODE_ERROR))
        return ST_ERROR;
    const Saved *s = state;
    if (!s || memcmp(s->magic, MAGIC, 8) != 0) {
        core_log(inst, ST_ERROR, "%s: %s", fn, s ? "not a state of this FMU" : "the state is NULL");
        return ST_ERROR;
    }
    inst->mode = (Mode)s->mode;
    inst->built = s->built;
    inst->dirty = s->dirty;
    inst->applied_at = s->applied_at;
    inst->failed = s->failed;
    inst->t0 = s->t0;
    memcpy(inst->reason, s->reason, sizeof inst->reason);
    memcpy(inst->built_params, s->built_params, sizeof s->built_params);
    memcpy(inst->published, s->published, sizeof s->published);
    memcpy(inst->values, s->values, sizeof s->values);
    inst->lazy_stale = LAZY_ALL;
    return ST_OK;
}

Status core_free_state(Instance *inst, void **state)
{
    if (!inst)
        return ST_ERROR;
    if (state && *state) {
        inst->dealloc(*state);
        *state = NULL;
    }
    return ST_OK;
}

/* the bytes of a state, in the host's byte order (a marker refuses the other):
 *   "MBEJNATV"  u32 format version  u32 0x01020304 (byte order)  64 bytes model identifier
 *   64 bytes build id  u32 FMI version  u32 MODEL_SIZE  u32 N_PUBLISHED  u32 N_PARAMETERS
 *   the saved instance (Saved without its magic)  u64 FNV-1a checksum of all the bytes before it */
#define FORMAT_VERSION 1
#define HEAD (8 + 4 + 4 + 64 + 64 + 4 * 4)
#define BODY (sizeof(Saved) - 8)

size_t core_state_size(void)
{
    return HEAD + BODY + 8;
}

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ULL;
    for (size_t k = 0; k < n; k++) {
        h ^= p[k];
        h *= 1099511628211ULL;
    }
    return h;
}

static void put32(unsigned char *p, uint32_t v)
{
    memcpy(p, &v, 4);
}

static uint32_t get32(const unsigned char *p)
{
    uint32_t v;
    memcpy(&v, p, 4);
    return v;
}

static void put_text(unsigned char *p, const char *s)
{
    memset(p, 0, 64);
    strncpy((char *)p, s, 63);
}

Status core_serialize(Instance *inst, const void *state, unsigned char *bytes, size_t size)
{
    const char *fn = inst->fmi_version == 2 ? "fmi2SerializeFMUstate" : "fmi3SerializeFMUState";
    const Saved *s = state;
    if (!s || memcmp(s->magic, MAGIC, 8) != 0 || !bytes) {
        core_log(inst, ST_ERROR, "%s: %s", fn, !bytes ? "the byte array is NULL" : "not a state of this FMU");
        return ST_ERROR;
    }
    if (size < core_state_size()) {
        core_log(inst, ST_ERROR, "%s: %lu bytes given, the state takes %lu", fn, (unsigned long)size,
                 (unsigned long)core_state_size());
        return ST_ERROR;
    }
    unsigned char *p = bytes;
    memcpy(p, "MBEJNATV", 8);
    put32(p + 8, FORMAT_VERSION);
    put32(p + 12, 0x01020304u);
    put_text(p + 16, MODEL_IDENTIFIER);
    put_text(p + 80, BUILD_ID);
    put32(p + 144, (uint32_t)inst->fmi_version);
    put32(p + 148, MODEL_SIZE);
    put32(p + 152, N_PUBLISHED);
    put32(p + 156, N_PARAMETERS);
    memcpy(p + HEAD, (const char *)s + 8, BODY);
    uint64_t h = fnv1a(p, HEAD + BODY);
    memcpy(p + HEAD + BODY, &h, 8);
    return ST_OK;
}

Status core_deserialize(Instance *inst, const unsigned char *bytes, size_t size, void **state)
{
    const char *fn = inst->fmi_version == 2 ? "fmi2DeSerializeFMUstate" : "fmi3DeserializeFMUState";
    const char *why = NULL;
    char text[256];
    if (!bytes || !state)
        why = "NULL bytes or state pointer";
    else if (size < HEAD || memcmp(bytes, "MBEJNATV", 8) != 0)
        why = "the bytes are not an FMU state of this FMU (no MBEJNATV header)";
    else if (get32(bytes + 8) != FORMAT_VERSION) {
        snprintf(text, sizeof text, "the state has format version %u, this FMU reads version %d", get32(bytes + 8),
                 FORMAT_VERSION);
        why = text;
    } else if (get32(bytes + 12) != 0x01020304u)
        why = "the state was saved on a host of the other byte order";
    else if (size != core_state_size()) {
        snprintf(text, sizeof text, "the state has %lu bytes, a state of this FMU %lu (truncated or of another build)",
                 (unsigned long)size, (unsigned long)core_state_size());
        why = text;
    } else {
        uint64_t h;
        memcpy(&h, bytes + HEAD + BODY, 8);
        if (h != fnv1a(bytes, HEAD + BODY))
            why = "the state's checksum does not match its contents: the bytes were changed or truncated";
        else if (strncmp((const char *)bytes + 16, MODEL_IDENTIFIER, 64) != 0) {
            snprintf(text, sizeof text, "the state was saved by model '%.63s', this is '%s'", (const char *)bytes + 16,
                     MODEL_IDENTIFIER);
            why = text;
        } else if (strncmp((const char *)bytes + 80, BUILD_ID, 64) != 0) {
            snprintf(text, sizeof text, "the state was saved by %s build '%.63s', this is build '%s': a state can be "
                     "restored only by the build that saved it", MODEL_IDENTIFIER, (const char *)bytes + 80, BUILD_ID);
            why = text;
        } else if (get32(bytes + 144) != (uint32_t)inst->fmi_version) {
            snprintf(text, sizeof text, "the state was saved by the FMI %u.0 FMU, this is the FMI %d.0 one",
                     get32(bytes + 144), inst->fmi_version);
            why = text;
        } else if (get32(bytes + 148) != MODEL_SIZE || get32(bytes + 152) != N_PUBLISHED ||
                   get32(bytes + 156) != N_PARAMETERS)
            why = "the state's array sizes are not this FMU's";
    }
    if (why) {
        core_log(inst, ST_ERROR, "%s refused the state: %s", fn, why);
        return ST_ERROR;
    }
    /* checked in a copy of its own: a refused state leaves the host's state object as it was */
    Saved *s = inst->alloc(1, sizeof(Saved));
    if (!s) {
        core_log(inst, ST_ERROR, "%s: out of memory", fn);
        return ST_ERROR;
    }
    memcpy(s->magic, MAGIC, 8);
    memcpy((char *)s + 8, bytes + HEAD, BODY);
    int mode = s->mode, bad = 0;
    char msg[256] = "its model array is not one this model can step";
    if (mode & ~(MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_STEP_FAILED | MODE_TERMINATED | MODE_ERROR) ||
        !mode) {
        snprintf(msg, sizeof msg, "its mode %d is not one of this FMU's", mode);
        bad = 1;
    } else {
        bad = MODEL_STATE_CHECK(s->values, inst->model, msg, sizeof msg) != 0;
    }
    if (bad) {  /* the checksum tells accidents, not edits: the model's structure is checked too */
        inst->dealloc(s);
        core_log(inst, ST_ERROR, "%s refused the state: %s", fn, msg);
        return ST_ERROR;
    }
    s->reason[sizeof s->reason - 1] = 0;
    Saved *old = *state;
    if (old && memcmp(old->magic, MAGIC, 8) == 0) {  /* a live state of this FMU: overwritten in place */
        memcpy(old, s, sizeof *s);
        inst->dealloc(s);
        s = old;
    }
    *state = s;
    return ST_OK;
}


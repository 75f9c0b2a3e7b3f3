/* The channel map of rig mode: which of a rig's channel names feeds which of
 * our channels, and how its values become our SI units (ours = rig * scale +
 * offset), with optional limits in our units. The ingest parsers
 * (ingest/ingest.h) look every field name up here; a DAQ that already sends
 * our names in our units needs no entry at all. Syntax and rules:
 * docs/rig.md, "Channel map".
 *
 * Threads: build the map on one thread (chanmap_create, chanmap_add), then
 * share it read-only: any number of threads may call the lookup and listing
 * functions at once. chanmap_add and chanmap_destroy must not run beside
 * them. */
#ifndef TORSION_CHANMAP_H
#define TORSION_CHANMAP_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "common/buf.h"

#define CHANMAP_NAME_MAX   63         /* bytes of a channel name, ours or the rig's */
#define CHANMAP_OURS_MAX   1024       /* our channels a map may know (indices fit uint16_t) */
#define CHANMAP_IGNORE     (-1)       /* chanmap_entry_t.ch of a channel the map drops on purpose */
#define CHANMAP_KEY_PREFIX "channel." /* configuration key of an entry: channel.<rig name> */

/* The largest magnitude a value may have in our units: the store keeps
 * float32 samples, and anything beyond would be stored as infinity. */
#define CHANMAP_VALUE_MAX 3.4028234663852886e38

typedef struct {
    const char *rig; /* the rig's channel name, NUL-terminated; owned by the map */
    int ch;          /* index into the caller's list of our channels, or CHANMAP_IGNORE */
    double scale;    /* ours = rig * scale + offset (1 and 0 for an identity entry) */
    double offset;   /* in our units */
    double min, max; /* limits in our units, inclusive, checked after scaling;
                      * -INFINITY / INFINITY when not configured */
    bool configured; /* from chanmap_add; false for the identity entries of chanmap_create */
    int id;          /* the entry's place in the listing: chanmap_get(m, id) is this entry */
} chanmap_entry_t;

typedef struct chanmap chanmap_t;

/* Creates a map for our channels ours[0..n_ours) (names such as
 * "shaft_in_torque_Nm"; copied, the caller keeps its array) with one
 * identity entry per name: the rig's name equal to ours, scale 1, offset 0,
 * no limits. The index of a name in ours is the `ch` the parsers report.
 * Names must be 1..CHANMAP_NAME_MAX bytes of printable UTF-8 without
 * blanks, all different; 1 <= n_ours <= CHANMAP_OURS_MAX. Returns the map
 * (free with chanmap_destroy) or NULL with why ("ours[3]: given twice",
 * "out of memory"). */
chanmap_t *chanmap_create(const char *const *ours, int n_ours, char *why, size_t why_len);

/* Frees the map and its names. NULL is accepted. */
void chanmap_destroy(chanmap_t *m);

/* Adds the entry of rig channel `rig` from one configuration value `spec`
 * (both NUL-terminated, copied). In torsiond's configuration file the entry
 * is the line `channel.<rig> = <spec>`, and spec reads
 *     <our_channel> [scale=<number>] [offset=<number>] [min=<number>] [max=<number>]
 * or `ignore` (the rig's channel is known and dropped without being
 * reported unknown). ours = rig * scale + offset (defaults 1 and 0; scale
 * must not be 0); min and max are limits in our units (each optional,
 * min < max). Options are separated by blanks, each given at most once;
 * numbers are decimal ("1000", "-0.5", "1e-3"; no hex, inf or nan).
 * rig is 1..CHANMAP_NAME_MAX bytes of UTF-8 without control characters and
 * without leading or trailing blanks. An entry for one of our own names
 * replaces its identity entry (a rig sending motor_torque_Nm in kN m:
 * `channel.motor_torque_Nm = motor_torque_Nm scale=1000`); several rig
 * names may feed the same channel of ours.
 * Returns 0, or TD_EINVAL with why naming the key ("channel.T1: scale:
 * expected a decimal number, got 'abc'", "channel.T1: given twice") and the
 * map unchanged, or TD_ENOMEM. Entry pointers obtained before are invalid
 * after a successful add. */
int chanmap_add(chanmap_t *m, const char *rig, const char *spec, char *why, size_t why_len);

/* The entry of the rig channel name[0..len) (need not be NUL-terminated),
 * or NULL when the map has none. Constant time (a hash table); thread-safe
 * on a map no longer being added to. The entry is owned by the map. */
const chanmap_entry_t *chanmap_find(const chanmap_t *m, const char *name, size_t len);

/* Listing, for status and docs: the number of entries and entry i
 * (0 <= i < count; NULL otherwise), identity entries first in the order of
 * ours (a replaced one keeps its place), then the others in the order they
 * were added. */
int chanmap_count(const chanmap_t *m);
const chanmap_entry_t *chanmap_get(const chanmap_t *m, int i);

/* Our channels: how many, the name of index ch (NULL when out of range),
 * and the index of a name (-1 when not ours). */
int chanmap_n_ours(const chanmap_t *m);
const char *chanmap_our_name(const chanmap_t *m, int ch);
int chanmap_our_index(const chanmap_t *m, const char *name);

/* Appends e's spec in the form chanmap_add reads ("shaft_in_torque_Nm
 * scale=1000 min=-5000 max=5000"; options at their defaults left out;
 * numbers with 17 significant digits, so that adding the text again gives
 * the same entry), or "ignore". */
void chanmap_format(const chanmap_t *m, const chanmap_entry_t *e, buf_t *b);

#endif

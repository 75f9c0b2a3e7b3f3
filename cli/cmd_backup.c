/* torsion backup: a consistent copy of a torsiond database, also while the
 * daemon writes it (storage/backup.h; docs/operations.md, "Backup"). */
#include <stdio.h>

#include "cli/cmds.h"
#include "common/buf.h"
#include "common/err.h"
#include "storage/backup.h"

static const char backup_help[] =
    "usage: torsion backup --db LIVE.db --out COPY.db [--json]\n"
    "  Copies the database LIVE.db, also while torsiond runs on it, to the new file COPY.db:\n"
    "  the last committed state as one file (no -wal), checked with PRAGMA integrity_check\n"
    "  before it appears; an existing COPY.db is never replaced. The daemon is not stopped\n"
    "  or slowed: the copy reads one snapshot beside its writer.\n"
    "  Restore: stop torsiond, move COPY.db to the database's path (removing LIVE.db-wal and\n"
    "  -shm), start it: it repairs what a copy of a running store lacks, as after a crash.\n"
    "  --json   the figures as JSON on stdout\n"
    "Exit 0 when the copy is in place, 1 when it failed (busy, disk), 2 on bad usage, a COPY\n"
    "that exists or a LIVE that is not a torsiond database.\n";

int cmd_backup(int argc, char **argv)
{
    arg_opt_t opts[] = {{"db", true, NULL}, {"out", true, NULL}, {"json", false, NULL},
                        {"help", false, NULL}, {NULL, false, NULL}};
    if (args_parse("backup", argc, argv, opts))
        return 2;
    if (args_get(opts, "help")) {
        fputs(backup_help, stdout);
        return 0;
    }
    const char *db = args_get(opts, "db"), *out = args_get(opts, "out");
    if (!db || !out) {
        fprintf(stderr, "torsion backup: --db and --out are required (torsion backup --help)\n");
        return 2;
    }
    store_backup_stats_t st;
    char why[1024];
    int rc = store_backup(db, out, &st, why, sizeof why);
    if (rc) {
        fprintf(stderr, "torsion %s\n", why);
        return rc == TD_ECONFLICT || rc == TD_EINVAL ? 2 : 1;
    }
    if (args_get(opts, "json")) {
        buf_t j = BUF_INIT;
        buf_puts(&j, "{\"out\":");
        buf_json_str(&j, out);
        buf_printf(&j, ",\"pages\":%lld,\"bytes\":%lld,\"seconds\":%.3f,\"integrity\":\"ok\"}\n",
                   st.pages, st.bytes, st.seconds);
        fputs(buf_error(&j) ? "{}\n" : buf_str(&j), stdout);
        buf_reset(&j);
    }
    fprintf(stderr, "torsion backup: %s -> %s: %lld pages, %.1f MB in %.2f s, integrity_check ok\n",
            db, out, st.pages, st.bytes / 1e6, st.seconds);
    return 0;
}

/* Routes of condition monitoring: the fatigue consumed at the shaft sections
 * and a channel's density with the model's and the tracked modes, and the
 * stored series of both (docs/api.md). */
#include "api/internal.h"

#include <math.h>
#include <string.h>

#include "api/query.h"

enum MHD_Result h_fatigue(req_t *r)
{
    static const char *const keys[] = {NULL};
    query_t q;
    enum MHD_Result ret;
    if (!query_read(r, &q, keys, &ret))
        return ret;
    NOT_IMPLEMENTED(r, fatigue);
    api_error_t err;
    memset(&err, 0, sizeof err);
    char *doc = NULL;
    int rc = r->a->be.fatigue(r->a->be.ctx, &doc, &err);
    if (rc < 0)
        return reply_backend_error(r, rc, &err, "fatigue");
    return reply_doc(r, 200, doc, JSON_TYPE, "fatigue");
}

enum MHD_Result h_spectrum(req_t *r)
{
    static const char *const keys[] = {"channel", "fmax", "window", NULL};
    query_t q;
    enum MHD_Result ret;
    if (!query_read(r, &q, keys, &ret))
        return ret;
    const char *channel = query_get(&q, "channel");
    if (!channel || !channel[0])
        return reply_error(r, 400,
                           "channel: required (shaft_in_torque_Nm, shaft_out_torque_Nm or "
                           "housing_angle_rad)");
    double fmax = INFINITY;
    const char *fs = query_get(&q, "fmax");
    if (fs && (!query_parse_number(fs, &fmax) || !(fmax > 0) || !isfinite(fmax)))
        return reply_error(r, 400, "fmax: must be a number of Hz > 0, got '%.40s'", fs);
    double window = NAN;
    const char *ws = query_get(&q, "window");
    if (ws && (!query_parse_number(ws, &window) || !(window > 0) || !isfinite(window)))
        return reply_error(r, 400, "window: must be a number of seconds > 0, got '%.40s'", ws);
    NOT_IMPLEMENTED(r, spectrum);
    api_error_t err;
    memset(&err, 0, sizeof err);
    char *doc = NULL;
    int rc = r->a->be.spectrum(r->a->be.ctx, channel, fmax, window, &doc, &err);
    if (rc < 0)
        return reply_backend_error(r, rc, &err, "spectrum");
    return reply_doc(r, 200, doc, JSON_TYPE, "spectrum");
}

enum MHD_Result h_modes_baseline(req_t *r)
{
    NOT_IMPLEMENTED(r, modes_baseline);
    api_error_t err;
    memset(&err, 0, sizeof err);
    char *doc = NULL;
    int rc = r->a->be.modes_baseline(r->a->be.ctx, buf_str(&r->body), &r->who, &doc, &err);
    if (rc < 0)
        return reply_backend_error(r, rc, &err, "baseline");
    return reply_doc(r, 200, doc, JSON_TYPE, "baseline");
}

/* The two history routes: from, to, points and the name parameter. */
static enum MHD_Result cm_history(req_t *r, const char *name_key, bool fatigue)
{
    const char *const keys[] = {"from", "to", "points", name_key, NULL};
    query_t q;
    enum MHD_Result ret;
    if (!query_read(r, &q, keys, &ret))
        return ret;
    api_cm_history_req_t h;
    char why[256];
    if (query_cm_history(&q, name_key, &h, why, sizeof why))
        return reply_error(r, 400, "%s", why);
    if (!fatigue && !h.name)
        return reply_error(r, 400,
                           "channel: required (shaft_in_torque_Nm, shaft_out_torque_Nm or "
                           "housing_angle_rad)");
    api_error_t err;
    memset(&err, 0, sizeof err);
    char *doc = NULL;
    int rc;
    if (fatigue) {
        NOT_IMPLEMENTED(r, fatigue_history);
        rc = r->a->be.fatigue_history(r->a->be.ctx, &h, &doc, &err);
    } else {
        NOT_IMPLEMENTED(r, modes_history);
        rc = r->a->be.modes_history(r->a->be.ctx, &h, &doc, &err);
    }
    const char *what = fatigue ? "fatigue history" : "modes history";
    if (rc < 0)
        return reply_backend_error(r, rc, &err, what);
    return reply_doc(r, 200, doc, JSON_TYPE, what);
}

enum MHD_Result h_fatigue_history(req_t *r)
{
    return cm_history(r, "section", true);
}

enum MHD_Result h_modes_history(req_t *r)
{
    return cm_history(r, "channel", false);
}

/* Sole load cells: the per-step kernel of sim_host/sole.py (see its module doc for the law).
 *
 * Built into _sole.so by `make venv`; called through ctypes once per physics step with a context
 * whose pointers (into MuJoCo's MjData and the sensor sample) stay valid for the data's life.
 * It only reads MjData: the physics is not touched.
 */

typedef struct {
  const double *contacts[2]; /* per foot: `slots` slots of `slot_size` numbers (found, force, pos) */
  const double *origin[2];   /* per foot: the sole box's centre, world frame (geom_xpos row) */
  const double *frame[2];    /* per foot: its orientation, row-major 3x3 (geom_xmat row) */
  double *out;               /* 8 corner forces: left FL FR RL RR, right FL FR RL RR */
  double hx, hy;             /* the sole's half length and half width */
  int slots, slot_size, found, normal, pos;
} sole_cells;

static double clamp(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

void sole_update(const sole_cells *c) {
  const double hx = c->hx, hy = c->hy, k = 1.0 / (4.0 * hx * hy);
  for (int f = 0; f < 2; f++) {
    const double *slot = c->contacts[f], *o = c->origin[f], *r = c->frame[f];
    /* Every filled slot holds the number of matched contacts; empty ones are all zero. */
    int n = (int)slot[c->found];
    if (n > c->slots) n = c->slots;
    double s = 0.0, sx = 0.0, sy = 0.0, sxy = 0.0; /* the load moments Σf, Σf·x, Σf·y, Σf·x·y */
    for (int i = 0; i < n; i++, slot += c->slot_size) {
      const double fn = slot[c->normal];
      const double *p = slot + c->pos;
      const double dx = p[0] - o[0], dy = p[1] - o[1], dz = p[2] - o[2];
      /* (x, y) in the sole frame: the columns of the frame are its axes in the world frame. */
      const double x = clamp(r[0] * dx + r[3] * dy + r[6] * dz, -hx, hx);
      const double y = clamp(r[1] * dx + r[4] * dy + r[7] * dz, -hy, hy);
      s += fn;
      sx += fn * x;
      sy += fn * y;
      sxy += fn * x * y;
    }
    double *out = c->out + 4 * f;
    const double base = hx * hy * s;
    out[0] = k * (base + hy * sx + hx * sy + sxy); /* front-left:  (hx + x)(hy + y) */
    out[1] = k * (base + hy * sx - hx * sy - sxy); /* front-right: (hx + x)(hy − y) */
    out[2] = k * (base - hy * sx + hx * sy - sxy); /* rear-left:   (hx − x)(hy + y) */
    out[3] = k * (base - hy * sx - hx * sy + sxy); /* rear-right:  (hx − x)(hy − y) */
  }
}

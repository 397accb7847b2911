/* Embree 3 side of inlay's ray-throughput bench: traces the rays that
 * `cargo bench -p inlay-render --bench rays -- --out DIR` wrote, through Embree's BVH over the
 * same triangles, one ray at a time (rtcIntersect1 / rtcOccluded1), and checks its answers
 * against inlay's. Not part of inlay: Debian's libembree-dev, built by benches/embree_rays.sh.
 *
 *   embree_rays CASE.rays [--threads N] [--quality low|medium|high] [--runs R]
 *
 * Prints one JSON line: build seconds (rtcCommitScene; the buffers are filled before), the
 * seconds of each run over the camera rays and the shadow rays, and how many answers differ
 * from inlay's (a hit against a miss, or hit distances apart by more than 1e-4 relative).
 *
 * File (little-endian): "INLAYRAY", u32 version 1, u64 T, T × 9 f32 (three vertices), u64 C,
 * C × 7 f32 camera rays (origin, direction, t_far), C f32 inlay's hit distance (inf: miss),
 * u64 S, S × 7 f32 shadow rays, S u8 inlay's occlusion (1 occluded). */
#include <embree3/rtcore.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now_s(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

static void die(const char *what) {
  fprintf(stderr, "embree_rays: %s\n", what);
  exit(1);
}

static void *read_n(FILE *f, size_t size, uint64_t n) {
  if (n > (SIZE_MAX / 2) / (size ? size : 1)) die("count too large");
  void *p = malloc(size * n + 16);
  if (!p) die("out of memory");
  if (n && fread(p, size, n, f) != n) die("file ends early");
  return p;
}

static uint64_t read_u64(FILE *f) {
  uint64_t v;
  if (fread(&v, 8, 1, f) != 1) die("file ends early");
  return v;
}

static void on_error(void *user, enum RTCError code, const char *msg) {
  (void)user;
  fprintf(stderr, "embree_rays: Embree error %d: %s\n", (int)code, msg ? msg : "");
  exit(1);
}

int main(int argc, char **argv) {
  if (argc < 2) die("usage: embree_rays CASE.rays [--threads N] [--quality low|medium|high] [--runs R]");
  int threads = 1, runs = 3;
  enum RTCBuildQuality quality = RTC_BUILD_QUALITY_MEDIUM;
  const char *quality_name = "medium";
  for (int i = 2; i < argc; i++) {
    if (!strcmp(argv[i], "--threads") && i + 1 < argc) threads = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--runs") && i + 1 < argc) runs = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--quality") && i + 1 < argc) {
      quality_name = argv[++i];
      if (!strcmp(quality_name, "low")) quality = RTC_BUILD_QUALITY_LOW;
      else if (!strcmp(quality_name, "medium")) quality = RTC_BUILD_QUALITY_MEDIUM;
      else if (!strcmp(quality_name, "high")) quality = RTC_BUILD_QUALITY_HIGH;
      else die("--quality: low, medium or high");
    } else die("unknown argument (valid: --threads N, --quality low|medium|high, --runs R)");
  }
  if (threads < 1 || runs < 1) die("--threads and --runs must be at least 1");

  FILE *f = fopen(argv[1], "rb");
  if (!f) die("cannot open the case file");
  char magic[8];
  uint32_t version;
  if (fread(magic, 1, 8, f) != 8 || memcmp(magic, "INLAYRAY", 8)) die("not a ray file");
  if (fread(&version, 4, 1, f) != 1 || version != 1) die("unknown version");
  uint64_t nt = read_u64(f);
  float *verts = read_n(f, 9 * sizeof(float), nt);
  uint64_t nc = read_u64(f);
  float *cam = read_n(f, 7 * sizeof(float), nc);
  float *cam_t = read_n(f, sizeof(float), nc);
  uint64_t ns = read_u64(f);
  float *shd = read_n(f, 7 * sizeof(float), ns);
  uint8_t *shd_occ = read_n(f, 1, ns);
  fclose(f);

  char config[64];
  snprintf(config, sizeof config, "threads=%d", threads);
  RTCDevice device = rtcNewDevice(config);
  if (!device) die("rtcNewDevice failed");
  rtcSetDeviceErrorFunction(device, on_error, NULL);

  double build_best = INFINITY, build_runs[16];
  RTCScene scene = NULL;
  for (int r = 0; r < runs && r < 16; r++) {
    if (scene) rtcReleaseScene(scene);
    scene = rtcNewScene(device);
    rtcSetSceneBuildQuality(scene, quality);
    RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
    rtcSetGeometryBuildQuality(g, quality);
    float *v = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), 3 * nt);
    unsigned *ix = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), nt);
    memcpy(v, verts, 9 * sizeof(float) * nt);
    for (uint64_t i = 0; i < 3 * nt; i++) ix[i] = (unsigned)i;
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);
    double t0 = now_s();
    rtcCommitScene(scene);
    build_runs[r] = now_s() - t0;
    if (build_runs[r] < build_best) build_best = build_runs[r];
  }

  struct RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  double cam_runs[16], shd_runs[16];
  uint64_t cam_hits = 0, cam_diff = 0, shd_occluded = 0, shd_diff = 0;
  for (int r = 0; r < runs && r < 16; r++) {
    double t0 = now_s();
    uint64_t hits = 0, diff = 0;
    for (uint64_t i = 0; i < nc; i++) {
      const float *q = cam + 7 * i;
      struct RTCRayHit rh;
      rh.ray.org_x = q[0]; rh.ray.org_y = q[1]; rh.ray.org_z = q[2];
      rh.ray.dir_x = q[3]; rh.ray.dir_y = q[4]; rh.ray.dir_z = q[5];
      rh.ray.tnear = 0.0f; rh.ray.tfar = q[6]; rh.ray.time = 0.0f;
      rh.ray.mask = 0xFFFFFFFFu; rh.ray.id = 0; rh.ray.flags = 0;
      rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
      rtcIntersect1(scene, &ctx, &rh);
      int hit = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
      hits += hit;
      float theirs = cam_t[i];
      int inlay_hit = isfinite(theirs);
      if (hit != inlay_hit || (hit && fabsf(rh.ray.tfar - theirs) > 1e-4f * theirs)) diff++;
    }
    cam_runs[r] = now_s() - t0;
    cam_hits = hits;
    cam_diff = diff;
    t0 = now_s();
    uint64_t occ = 0;
    diff = 0;
    for (uint64_t i = 0; i < ns; i++) {
      const float *q = shd + 7 * i;
      struct RTCRay ray;
      ray.org_x = q[0]; ray.org_y = q[1]; ray.org_z = q[2];
      ray.dir_x = q[3]; ray.dir_y = q[4]; ray.dir_z = q[5];
      ray.tnear = 0.0f; ray.tfar = q[6]; ray.time = 0.0f;
      ray.mask = 0xFFFFFFFFu; ray.id = 0; ray.flags = 0;
      rtcOccluded1(scene, &ctx, &ray);
      int o = ray.tfar == -INFINITY;
      occ += o;
      diff += o != (shd_occ[i] != 0);
    }
    shd_runs[r] = now_s() - t0;
    shd_occluded = occ;
    shd_diff = diff;
  }
  int n = runs < 16 ? runs : 16;
  printf("{\"triangles\": %llu, \"threads\": %d, \"quality\": \"%s\", \"build_s\": [", (unsigned long long)nt, threads,
         quality_name);
  for (int r = 0; r < n; r++) printf("%s%.6f", r ? ", " : "", build_runs[r]);
  printf("], \"camera_rays\": %llu, \"camera_s\": [", (unsigned long long)nc);
  for (int r = 0; r < n; r++) printf("%s%.6f", r ? ", " : "", cam_runs[r]);
  printf("], \"camera_hits\": %llu, \"camera_differ\": %llu, \"shadow_rays\": %llu, \"shadow_s\": [",
         (unsigned long long)cam_hits, (unsigned long long)cam_diff, (unsigned long long)ns);
  for (int r = 0; r < n; r++) printf("%s%.6f", r ? ", " : "", shd_runs[r]);
  printf("], \"shadow_occluded\": %llu, \"shadow_differ\": %llu}\n", (unsigned long long)shd_occluded,
         (unsigned long long)shd_diff);
  rtcReleaseScene(scene);
  rtcReleaseDevice(device);
  free(verts); free(cam); free(cam_t); free(shd); free(shd_occ);
  return 0;
}

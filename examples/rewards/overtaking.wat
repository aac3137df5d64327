;; overtaking.rhai by hand as a WebAssembly reward, showing the ABI: `obs.<variable>`
;; getters in, `reward.<component>` sinks out, `reward` exported. The same eight
;; components; `exp` is computed in the module (range reduction and a polynomial), as
;; a reward module may import nothing but observations and sinks.
(module
  (import "obs" "progress_step" (func $progress_step (result f64)))
  (import "obs" "speed_ratio" (func $speed_ratio (result f64)))
  (import "obs" "min_ttc" (func $min_ttc (result f64)))
  (import "obs" "collision" (func $collision (result f64)))
  (import "obs" "front_gap" (func $front_gap (result f64)))
  (import "obs" "ego_speed" (func $ego_speed (result f64)))
  (import "obs" "lane_offset" (func $lane_offset (result f64)))
  (import "obs" "heading_error" (func $heading_error (result f64)))
  (import "obs" "ego_jerk" (func $ego_jerk (result f64)))
  (import "obs" "steering_rate" (func $steering_rate (result f64)))
  (import "obs" "lane_change" (func $lane_change (result f64)))
  (import "obs" "success" (func $success (result f64)))
  (import "obs" "off_road" (func $off_road (result f64)))
  (import "obs" "timeout" (func $timeout (result f64)))
  (import "reward" "progress" (func $progress (param f64)))
  (import "reward" "speed" (func $speed (param f64)))
  (import "reward" "safety" (func $safety (param f64)))
  (import "reward" "headway" (func $headway (param f64)))
  (import "reward" "lane_keeping" (func $lane_keeping (param f64)))
  (import "reward" "comfort" (func $comfort (param f64)))
  (import "reward" "lane_change" (func $lane_change_c (param f64)))
  (import "reward" "terminal" (func $terminal (param f64)))

  ;; clamp(x, lo, hi) = min(max(x, lo), hi)
  (func $clamp (param $x f64) (param $lo f64) (param $hi f64) (result f64)
    (f64.min (f64.max (local.get $x) (local.get $lo)) (local.get $hi)))

  ;; exp(x) for |x| < 700: x = k ln2 + r, exp(r) by a degree-11 Taylor polynomial in
  ;; Estrin's scheme (pairs c0 + c1 r, then r^2, r^4, r^8): four dependent steps where
  ;; Horner's rule takes eleven, so the multiplies overlap.
  (func $exp (param $x f64) (result f64)
    (local $k f64) (local $r f64) (local $p f64) (local $r2 f64) (local $r4 f64)
    (local.set $k (f64.nearest (f64.mul (local.get $x) (f64.const 1.4426950408889634))))
    (local.set $r (f64.sub (local.get $x) (f64.mul (local.get $k) (f64.const 0.6931471805599453))))
    (local.set $r2 (f64.mul (local.get $r) (local.get $r)))
    (local.set $r4 (f64.mul (local.get $r2) (local.get $r2)))
    (local.set $p (f64.add
      (f64.add (f64.add (f64.add (f64.const 1) (f64.mul (f64.const 1) (local.get $r))) (f64.mul (f64.add (f64.const 0.5) (f64.mul (f64.const 0.16666666666666666) (local.get $r))) (local.get $r2)))
               (f64.mul (f64.add (f64.add (f64.const 0.041666666666666664) (f64.mul (f64.const 0.008333333333333333) (local.get $r))) (f64.mul (f64.add (f64.const 0.001388888888888889) (f64.mul (f64.const 0.0001984126984126984) (local.get $r))) (local.get $r2))) (local.get $r4)))
      (f64.mul (f64.add (f64.add (f64.const 2.48015873015873e-05) (f64.mul (f64.const 2.755731922398589e-06) (local.get $r))) (f64.mul (f64.add (f64.const 2.755731922398589e-07) (f64.mul (f64.const 2.505210838544172e-08) (local.get $r))) (local.get $r2))) (f64.mul (local.get $r4) (local.get $r4)))))
    ;; times 2^k, built from the exponent bits
    (f64.mul (local.get $p)
      (f64.reinterpret_i64 (i64.shl (i64.add (i64.trunc_f64_s (local.get $k)) (i64.const 1023)) (i64.const 52)))))

  (func (export "reward")
    (local $r f64) (local $gap f64)
    ;; progress: clamp(progress_step / 2.5, -1, 1)
    (call $progress (call $clamp (f64.div (call $progress_step) (f64.const 2.5)) (f64.const -1) (f64.const 1)))
    ;; speed: 0.5 * (r <= 1 ? r : 1 - 3 (r - 1))
    (local.set $r (call $speed_ratio))
    (call $speed (f64.mul (f64.const 0.5)
      (if (result f64) (f64.le (local.get $r) (f64.const 1))
        (then (local.get $r))
        (else (f64.sub (f64.const 1) (f64.mul (f64.const 3) (f64.sub (local.get $r) (f64.const 1))))))))
    ;; safety: collision ? -100 : -0.5 exp(-clamp(min_ttc, 0, 10) / 1.5)
    (call $safety
      (if (result f64) (f64.ne (call $collision) (f64.const 0))
        (then (f64.const -100))
        (else (f64.mul (f64.const -0.5)
          (call $exp (f64.div (f64.neg (call $clamp (call $min_ttc) (f64.const 0) (f64.const 10))) (f64.const 1.5)))))))
    ;; headway: time gap t = front_gap / max(ego_speed, 1); t < 2 ? -(2 - t) / 2 : 0
    (local.set $gap (f64.div (call $front_gap) (f64.max (call $ego_speed) (f64.const 1))))
    (call $headway
      (if (result f64) (f64.lt (local.get $gap) (f64.const 2))
        (then (f64.mul (f64.neg (f64.sub (f64.const 2) (local.get $gap))) (f64.const 0.5)))
        (else (f64.const 0))))
    ;; lane keeping: -0.1 min(|offset|, 2) - 0.15 |heading error|
    (call $lane_keeping (f64.sub
      (f64.mul (f64.const -0.1) (f64.min (f64.abs (call $lane_offset)) (f64.const 2)))
      (f64.mul (f64.const 0.15) (f64.abs (call $heading_error)))))
    ;; comfort: -0.005 min(|jerk|, 20) - 0.05 |steering rate|
    (call $comfort (f64.sub
      (f64.mul (f64.const -0.005) (f64.min (f64.abs (call $ego_jerk)) (f64.const 20)))
      (f64.mul (f64.const 0.05) (f64.abs (call $steering_rate)))))
    ;; lane change on a free road: -0.1
    (call $lane_change_c
      (if (result f64) (i32.and (f64.ne (call $lane_change) (f64.const 0)) (f64.gt (call $front_gap) (f64.const 60)))
        (then (f64.const -0.1)) (else (f64.const 0))))
    ;; terminal: success 10, off road -100, timeout -5, else -0.01 per step
    (call $terminal
      (if (result f64) (f64.ne (call $success) (f64.const 0))
        (then (f64.const 10))
        (else (if (result f64) (f64.ne (call $off_road) (f64.const 0))
          (then (f64.const -100))
          (else (if (result f64) (f64.ne (call $timeout) (f64.const 0))
            (then (f64.const -5)) (else (f64.const -0.01)))))))))
)

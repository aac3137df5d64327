;; The same idea as a hand-written WebAssembly reward, showing the ABI:
;; `obs.<variable>` getters in, `reward.<component>` sinks out, `reward` exported.
(module
  (import "obs" "progress_step" (func $progress_step (result f64)))
  (import "obs" "speed_ratio" (func $speed_ratio (result f64)))
  (import "obs" "collision" (func $collision (result f64)))
  (import "obs" "lane_offset" (func $lane_offset (result f64)))
  (import "reward" "progress" (func $progress (param f64)))
  (import "reward" "speed" (func $speed (param f64)))
  (import "reward" "safety" (func $safety (param f64)))
  (import "reward" "lane_keeping" (func $lane_keeping (param f64)))
  (func (export "reward")
    ;; progress: clamp(progress_step / 2.5, -1, 1)
    (call $progress
      (f64.min (f64.const 1) (f64.max (f64.const -1)
        (f64.div (call $progress_step) (f64.const 2.5)))))
    ;; speed: 0.5 * min(speed_ratio, 1)
    (call $speed (f64.mul (f64.const 0.5) (f64.min (call $speed_ratio) (f64.const 1))))
    ;; safety: -20 on a collision
    (call $safety (f64.mul (call $collision) (f64.const -20)))
    ;; lane keeping: -0.2 * |lane_offset|
    (call $lane_keeping (f64.mul (f64.const -0.2) (f64.abs (call $lane_offset))))))

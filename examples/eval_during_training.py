"""Evaluation during training: every 2 iterations, 5 episodes from fixed seeds, into
metrics.csv and TensorBoard; the best policy kept as policy_best.pt; a callback that
prints each evaluation as it comes."""

import bcgail


class PrintEvaluations:
    def on_evaluation(self, row: dict) -> None:
        print(f"iteration {row['iteration']:>2}  steps {row['env_steps']:>6}  "
              f"eval return {row['eval_return']:.1f}  normalised {row['eval_score']:.2f}")


run = bcgail.train(env="Hopper-v5", algo="bc-gail", steps=98_304, eval_every=2,
                   eval_episodes_during=5, eval_episodes=5, out="runs/eval-curve",
                   callbacks=[PrintEvaluations()])
best = max(run.evaluations, key=lambda r: r["eval_return"])
print(f"{len(run.evaluations)} evaluations; best {best['eval_return']:.1f} at "
      f"{int(best['env_steps'])} steps (policy_best.pt)")

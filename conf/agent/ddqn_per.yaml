# Double DQN with prioritized replay: the reference's hyper-parameters (vpp.agents.DQNConfig).
gamma: 0.99
lr: 1.0e-4
adam_eps: 1.0e-6
lr_milestones: [500, 1000]   # episodes after which the learning rate is halved
lr_gamma: 0.5
batch_size: 32
replay_start: 64
capacity: 40000
prioritized: true
alpha: 0.6
beta_start: 0.4
beta_end: 1.0
beta_frames: 100000
eps_start: 0.5
eps_end: 0.1
eps_frames: 20000
double_dqn: true
delay_value: true
loss_function: smooth_l1     # Huber
target_update: soft
tau: 0.01
target_every: 20             # soft update every 20 gradient steps (the reference)
hard_every: 1000
updates_per_frame: 1.0       # gradient steps per environment-step
grad_clip: 10.0
n_steps: 1                   # n-step returns (TorchRL MultiStepTransform); 1 = TD(0)
action_mask: false           # act only among actions that change the pose (the env's action_mask)
precision: fp32              # bf16: the update's forward passes under bfloat16 autocast (fp32 weights, loss, priorities)

"""ResNet-50 defined in the project, with torchvision's module and parameter names, so that a
torchvision-format weight file (``resnet50-*.pth``: ``conv1.weight``, ``layer1.0.conv2.weight``,
``fc.bias``, ...) loads with ``load_state_dict``.

It is ResNet "v1.5" as torchvision's: the stride of a bottleneck sits on its 3x3 convolution;
``replace_stride_with_dilation=(False, False, True)`` dilates layer4 instead of striding it
(output stride 16, as the paper's networks). ``features_only=True`` drops ``avgpool`` and ``fc``
and returns layer4's feature map (what torchvision's ``IntermediateLayerGetter(..., {"layer4":
...})`` returns), the form the ray networks use.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


def conv3x3(cin: int, cout: int, stride: int = 1, groups: int = 1, dilation: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 3, stride=stride, padding=dilation, groups=groups, bias=False, dilation=dilation)


def conv1x1(cin: int, cout: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 1, stride=stride, bias=False)


class Bottleneck(nn.Module):
    """1x1 -> 3x3 (stride, dilation) -> 1x1 (x4 channels), residual, ReLU; torchvision's names."""

    expansion = 4

    def __init__(
        self,
        inplanes: int,
        planes: int,
        stride: int = 1,
        downsample: nn.Module | None = None,
        groups: int = 1,
        base_width: int = 64,
        dilation: int = 1,
    ):
        super().__init__()
        width = int(planes * (base_width / 64.0)) * groups
        self.conv1 = conv1x1(inplanes, width)
        self.bn1 = nn.BatchNorm2d(width)
        self.conv2 = conv3x3(width, width, stride, groups, dilation)
        self.bn2 = nn.BatchNorm2d(width)
        self.conv3 = conv1x1(width, planes * self.expansion)
        self.bn3 = nn.BatchNorm2d(planes * self.expansion)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample
        self.stride = stride

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        if self.downsample is not None:
            identity = self.downsample(x)
        return self.relu(out + identity)


class ResNet(nn.Module):
    """torchvision's ResNet with Bottleneck blocks (``layers=(3, 4, 6, 3)`` is ResNet-50).

    :param replace_stride_with_dilation: per layer2..layer4, dilate instead of striding.
    :param features_only: no ``avgpool``/``fc``; ``forward`` returns layer4's map (N, 2048, h, w).
    """

    def __init__(
        self,
        layers: Sequence[int] = (3, 4, 6, 3),
        num_classes: int = 1000,
        replace_stride_with_dilation: Sequence[bool] = (False, False, False),
        features_only: bool = False,
        groups: int = 1,
        width_per_group: int = 64,
    ):
        super().__init__()
        if len(replace_stride_with_dilation) != 3:
            raise ValueError("replace_stride_with_dilation: expected 3 booleans (layer2, layer3, layer4)")
        self.inplanes = 64
        self.dilation = 1
        self.groups = groups
        self.base_width = width_per_group
        self.features_only = features_only
        self.conv1 = nn.Conv2d(3, self.inplanes, kernel_size=7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(self.inplanes)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        self.layer1 = self._make_layer(64, layers[0])
        self.layer2 = self._make_layer(128, layers[1], stride=2, dilate=replace_stride_with_dilation[0])
        self.layer3 = self._make_layer(256, layers[2], stride=2, dilate=replace_stride_with_dilation[1])
        self.layer4 = self._make_layer(512, layers[3], stride=2, dilate=replace_stride_with_dilation[2])
        self.out_channels = 512 * Bottleneck.expansion
        self.output_stride = 4 * 2 ** sum(not d for d in replace_stride_with_dilation)
        if not features_only:
            self.avgpool = nn.AdaptiveAvgPool2d((1, 1))
            self.fc = nn.Linear(512 * Bottleneck.expansion, num_classes)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, (nn.BatchNorm2d, nn.GroupNorm)):
                nn.init.constant_(m.weight, 1)
                nn.init.constant_(m.bias, 0)

    def _make_layer(self, planes: int, blocks: int, stride: int = 1, dilate: bool = False) -> nn.Sequential:
        downsample = None
        previous_dilation = self.dilation
        if dilate:
            self.dilation *= stride
            stride = 1
        if stride != 1 or self.inplanes != planes * Bottleneck.expansion:
            downsample = nn.Sequential(
                conv1x1(self.inplanes, planes * Bottleneck.expansion, stride),
                nn.BatchNorm2d(planes * Bottleneck.expansion),
            )
        layers = [
            Bottleneck(self.inplanes, planes, stride, downsample, self.groups, self.base_width, previous_dilation)
        ]
        self.inplanes = planes * Bottleneck.expansion
        for _ in range(1, blocks):
            layers.append(
                Bottleneck(
                    self.inplanes, planes, groups=self.groups, base_width=self.base_width, dilation=self.dilation
                )
            )
        return nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        if self.features_only:
            return x
        return self.fc(torch.flatten(self.avgpool(x), 1))


def resnet50(
    replace_stride_with_dilation: Sequence[bool] = (False, False, False),
    features_only: bool = False,
    num_classes: int = 1000,
) -> ResNet:
    """ResNet-50 (randomly initialised; load torchvision weights with ``load_torchvision_weights``)."""
    return ResNet((3, 4, 6, 3), num_classes, replace_stride_with_dilation, features_only)


def load_torchvision_weights(model: ResNet, path_or_state) -> None:
    """Load a torchvision ResNet-50 state dict (a ``.pth`` file or a dict) into ``model``;
    ``fc.*`` is skipped when the model has no classifier. Missing or unexpected keys raise
    ``NetError`` listing them."""
    from .config import NetError

    state = (
        torch.load(path_or_state, map_location="cpu", weights_only=True)
        if not isinstance(path_or_state, dict)
        else path_or_state
    )
    if model.features_only:
        state = {k: v for k, v in state.items() if not k.startswith("fc.")}
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    if missing or unexpected:
        raise NetError(
            f"torchvision ResNet-50 weights: missing keys {missing[:8]}{'...' if len(missing) > 8 else ''}, "
            f"unexpected keys {unexpected[:8]}{'...' if len(unexpected) > 8 else ''}"
        )
    bad = [k for k in own if tuple(own[k].shape) != tuple(state[k].shape)]
    if bad:
        raise NetError(f"torchvision ResNet-50 weights: wrong shapes for {bad[:8]}")
    model.load_state_dict(state)
